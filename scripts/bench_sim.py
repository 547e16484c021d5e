"""How fast the simulated worlds are: render and place_object of a tabletop world, press,
observe, wait and render of a device world (no ROS).

    python scripts/bench_sim.py feature_adaptation [--frames 100]
    python scripts/bench_sim.py --device washing_machine [--button start]

CPU time (this process only) is the figure to compare across machines: wall time also counts
whatever else shares the cores.
"""

from __future__ import annotations

import argparse
import time

from tli_sim.device_world import DeviceWorld, OBSERVE, PRESS_PREFIX, WAIT
from tli_sim.world import World


def tabletop_benchmark(scenario_name: str = 'feature_adaptation', frames: int = 50,
              seed: int = 0) -> dict[str, float]:
    """Mean wall and CPU time of render() and place_object() for a scenario [ms].

    CPU time (this process only) is the figure to compare across machines: wall time also
    counts whatever else shares the cores.
    """
    from tli_sim.scenario import load_scenario

    def timed(action, count: int) -> tuple[float, float]:
        wall, cpu = time.perf_counter(), time.process_time()
        for _ in range(count):
            action()
        return ((time.perf_counter() - wall) / count * 1e3,
                (time.process_time() - cpu) / count * 1e3)

    with World(load_scenario(scenario_name), seed) as world:
        place_wall, place_cpu = timed(world.place_object, 10)
        world.render()
        render_wall, render_cpu = timed(world.render, frames)
        cam = world.scenario.world.camera
    return {'width': cam.width, 'height': cam.height, 'render_ms': render_wall,
            'render_cpu_ms': render_cpu, 'place_ms': place_wall, 'place_cpu_ms': place_cpu}


def device_benchmark(name: str = 'washing_machine', seed: int = 0,
              button: str = '') -> dict[str, float | str]:
    """Sim and wall time of a press (of `button`, default: the device file's first button), an
    observe, a wait and a render."""
    from tli_sim.device import load_device_scenario
    out: dict[str, float | str] = {}
    scenario = load_device_scenario(name)
    press = PRESS_PREFIX + scenario.device.button(button or
                                                  scenario.device.button_names[0]).name
    out['button'] = press
    with DeviceWorld(scenario, seed) as world:
        for key, action in (('press', press), ('observe', OBSERVE), ('wait', WAIT),
                            ('press_from_clear', press)):
            wall = time.perf_counter()
            result = world.run(action)
            out[f'{key}_sim_s'] = result.duration
            out[f'{key}_wall_ms'] = (time.perf_counter() - wall) * 1e3
        world.render()
        wall = time.perf_counter()
        for _ in range(20):
            world.render()
        out['render_wall_ms'] = (time.perf_counter() - wall) / 20 * 1e3
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('world', nargs='?', default='', help='a tabletop scenario or, with '
                        '--device, a device file (default feature_adaptation / washing_machine)')
    parser.add_argument('--device', action='store_true', help='time a device world')
    parser.add_argument('--frames', type=int, default=50)
    parser.add_argument('--button', default='', help='device: the button to press')
    args = parser.parse_args()
    if args.device:
        print(device_benchmark(args.world or 'washing_machine', 0, args.button))
        return
    name = args.world or 'feature_adaptation'
    r = tabletop_benchmark(name, args.frames)
    print(f'{name}: {r["width"]}x{r["height"]} render {r["render_ms"]:.1f} ms/frame '
          f'(cpu {r["render_cpu_ms"]:.1f} ms), place_object {r["place_ms"]:.1f} ms '
          f'(cpu {r["place_cpu_ms"]:.1f} ms)')


if __name__ == '__main__':
    main()
