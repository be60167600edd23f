"""Host cost of the CAN path per cycle (no waiting), and the bus load of one cycle's frames.

    python benchmarks/bench_can_cycle.py

The host cost comes from scara_hil.app.host_cycle (also behind `scara-hil bench`); the bus load
from the frames' worst-case bit lengths.
"""
from pathlib import Path

from scara_hil.can.bus_load import cycle_load, frame_bits
from scara_hil.config import load_experiment
from scara_hil.app.host_cycle import PHASES, host_phases

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def main():
    paper = load_experiment(CONFIG)
    period = paper.sample_period
    figures = host_phases(paper)
    drives = [d.description for d in paper.bus.drives]
    sizes = ([p.layout.size for d in drives for p in d.rpdos] + [0]
             + [p.layout.size for d in drives for p in d.tpdos])
    load = cycle_load(sizes, period, paper.bus.bitrate)
    print(f"host work per cycle, the loop's own phases over drives that answer at once: median "
          f"{figures['whole_us']:.1f} µs = {figures['whole_us'] / (period * 1e6):.3f} of the period ("
          + ", ".join(f"{name} {figures[name + '_us']:.1f}" for name in PHASES) + ")")
    print(f"canopen's PDO path for the wire exchange alone, beside it: {figures['canopen_pdo_path_us']:.1f} µs; "
          f"ours: wire {figures['wire_us'] / figures['canopen_pdo_path_us']:.2f}, whole cycle "
          f"{figures['whole_over_canopen']:.2f} of it")
    print(f"whole cycle through the emulated drives in lockstep: median {figures['emulated_cycle_us']:.0f} µs, "
          f"p99 {figures['emulated_cycle_p99_us']:.0f} µs ({figures['emulated_cycle_us'] / (period * 1e6):.2f} of the "
          f"period)")
    print(f"frames per cycle: {len(sizes)} with data bytes {sizes}; worst-case bits "
          f"{[frame_bits(n) for n in sizes]} = {sum(frame_bits(n) for n in sizes)} bits")
    print(f"bus load at {paper.bus.bitrate / 1e6:g} Mbit/s and {1 / period:g} Hz: {100 * load:.1f} % "
          f"(limit 50 %: ratio {load / 0.5:.2f})")


if __name__ == "__main__":
    main()
