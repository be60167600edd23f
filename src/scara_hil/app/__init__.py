"""The commands behind `scara-hil` (cli.py parses, these do the work), callable from Python:

    simulate.run_one / run_experiment   simulate, experiment: the fast simulator and the paper's report
    run.run_and_report                  run: the trials through a rig, logged, summarised, replayed
    doctor.diagnose                     doctor: is this machine and this lab rig ready to run
    bench.bench                         bench: the loop's and the CAN path's costs
"""
