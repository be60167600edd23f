"""Host cost of the CAN path per cycle (no waiting), and the bus load of one cycle's frames.

    python benchmarks/bench_can_cycle.py

The host cost comes from scara_hil.app.bench (also behind `scara-hil bench`); the bus load
from the frames' worst-case bit lengths.
"""
from pathlib import Path

from scara_hil.can.bus_load import cycle_load, frame_bits
from scara_hil.config import load_experiment
from scara_hil.app.bench import host_cycle_us

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def main():
    paper = load_experiment(CONFIG)
    period = paper.sample_period
    figures = host_cycle_us(paper)
    drives = [d.description for d in paper.bus.drives]
    sizes = ([p.layout.size for d in drives for p in d.rpdos] + [0]
             + [p.layout.size for d in drives for p in d.tpdos])
    load = cycle_load(sizes, period, paper.bus.bitrate)
    print(f"host work per cycle (encode 2 RPDOs + SYNC, decode 4 TPDOs, CiA 402 check, controller step): "
          f"median {figures['host_cycle_us']:.1f} µs = {figures['host_cycle_us'] / (period * 1e6):.3f} of the period")
    print(f"whole cycle over the virtual bus with the emulator: median {figures['whole_cycle_us']:.0f} µs, "
          f"p99 {figures['whole_cycle_p99_us']:.0f} µs ({figures['whole_cycle_us'] / (period * 1e6):.2f} of the period)")
    print(f"frames per cycle: {len(sizes)} with data bytes {sizes}; worst-case bits "
          f"{[frame_bits(n) for n in sizes]} = {sum(frame_bits(n) for n in sizes)} bits")
    print(f"bus load at {paper.bus.bitrate / 1e6:g} Mbit/s and {1 / period:g} Hz: {100 * load:.1f} % "
          f"(limit 50 %: ratio {load / 0.5:.2f})")


if __name__ == "__main__":
    main()
