"""The Foxglove layout for live_view's channels (share/tli_bringup/foxglove/tli.json).

Built with foxglove-sdk's layout types, so that it follows the Foxglove layout format:

    python -m tli_bringup.live_layout --write    # after changing the layout here
    python -m tli_bringup.live_layout --check    # the shipped file is what this builds
    python -m tli_bringup.live_layout --namespace /robot1 --output robot1.json

Panels: the camera with the outline and the recognised label; the verdicts as a table (each
with its criteria); O_t and the thinking state as readable trees; plots of the accuracy and
scores, the evidence cost, Phi_t per kind of need and source, routine length and task time;
the device panel. The shipped file is for a live view in the root namespace; --namespace
writes one for a view elsewhere (its channels are resolved there, as the view's are).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

SOURCE = pathlib.Path(__file__).resolve().parents[1] / 'foxglove' / 'tli.json'


def layout(namespace: str = '/'):
    """The layout for a live view in `namespace` (its channels are resolved there)."""
    import foxglove.layouts as fl

    from tli_bringup.live_view import ANNOTATIONS_CHANNEL, channel, IMAGE_CHANNEL

    def at(name: str) -> str:
        return channel(name, namespace)

    def plot(title: str, *series: tuple[str, str]):
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=value, label=label) for value, label in series],
            show_legend=True))

    def split(direction: str, *items):
        return fl.SplitContainer(direction=direction, items=[
            fl.SplitItem(proportion=p, content=c) for p, c in items])

    camera = fl.ImagePanel(title='camera: outline and recognised label', config=fl.ImageConfig(
        image_mode=fl.ImageModeConfig(
            image_topic=at(IMAGE_CHANNEL),
            annotations={at(ANNOTATIONS_CHANNEL): fl.ImageAnnotationSettings(visible=True)})))
    verdicts = fl.TablePanel(title='verdicts (criteria: value, threshold, passed)',
                             config=fl.TableConfig(topic_path=at('tli/verdicts')))
    objects = fl.RawMessagesPanel(title='O_t', config=fl.RawMessagesConfig(
        topic_path=at('tli/objects')))
    thinking = fl.RawMessagesPanel(title='thinking', config=fl.RawMessagesConfig(
        topic_path=at('tli/thinking')))
    plans = fl.RawMessagesPanel(title='last plan', config=fl.RawMessagesConfig(
        topic_path=at('tli/plans')))
    panel = fl.RawMessagesPanel(title='device panel', config=fl.RawMessagesConfig(
        topic_path=at('tli/device/panel')))
    scores = plot('accuracy and scores',
                  (at('tli/series') + '.validation_score', 'M_t validation accuracy'),
                  (at('tli/series') + '.evaluated_score', 'evaluated score'),
                  (at('tli/series') + '.unexplained_share', 'unexplained share'))
    cost = plot('evidence cost', (at('tli/series') + '.evidence_cost', 'evidence cost'),
                (at('tli/series') + '.cycles', 'cycles'))
    phi = plot('Phi_t: posterior mean per kind of need and source',
               (at('tli/series') + '.phi[:].mean', 'Phi_t'))
    routines = plot('routines', (at('tli/series') + '.routine_length[:].steps', 'routine length'),
                    (at('tli/series') + '.task_time', 'task time [s]'))
    return fl.Layout(content=split(
        'row',
        (2, split('column', (3, camera), (2, verdicts))),
        (1, split('column', (2, objects), (1, thinking), (1, plans), (1, panel))),
        (2, split('column', (1, scores), (1, cost), (1, phi), (1, routines)))))


def text(namespace: str = '/') -> str:
    return json.dumps(json.loads(layout(namespace).to_json()), indent=1, sort_keys=True) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--write', action='store_true')
    group.add_argument('--check', action='store_true')
    group.add_argument('--output', type=pathlib.Path,
                       help='write the layout for a live view in --namespace to this file')
    parser.add_argument('--namespace', default='/', help="the live view's namespace (--output)")
    args = parser.parse_args(argv)
    if args.output:
        args.output.write_text(text(args.namespace))
        print(f'wrote {args.output} (channels in {args.namespace})')
        return 0
    if args.write:
        SOURCE.parent.mkdir(parents=True, exist_ok=True)
        SOURCE.write_text(text())
        print(f'wrote {SOURCE}')
        return 0
    if not SOURCE.exists() or SOURCE.read_text() != text():
        print(f'{SOURCE} is not what live_layout builds: run python -m tli_bringup.live_layout '
              '--write', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
