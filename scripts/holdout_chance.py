"""How often the sequential fresh held-out check accepts a useless candidate (no ROS).

A useless candidate disagrees with the current objects on a share of the fresh episodes, each
disagreement won by either side by chance. Up to 1 + extensions looks at growing fresh sets
(a batch each), as thinking's inputs verification takes them; `reasoning.verify` decides each
look. Printed for the level shared among the looks (since 8ad80de) and for the level at every
look (before it).

    python scripts/holdout_chance.py [--confidence 0.95] [--extensions 2] [--batch 16]
"""

from __future__ import annotations

import argparse

import numpy as np
from tli_thinking.reasoning import VerificationProtocol, verify

SPLITS = ([0.4, 0.4, 0.6, 0.4, 0.4], [0.6, 0.6, 0.8, 0.6, 0.6])   # the repeated splits pass


def chance_acceptance(protocol: VerificationProtocol, batch: int, disagree: float, draws: int,
                      seed: int) -> float:
    rng = np.random.default_rng(seed)
    accepted = 0
    for _ in range(draws):
        won = lost = 0
        for _look in range(1 + protocol.holdout_extensions):
            flips = rng.random(batch) < disagree
            sides = rng.random(batch) < 0.5
            won += int(np.sum(flips & sides))
            lost += int(np.sum(flips & ~sides))
            v = verify(*SPLITS, protocol, 0.5, 0.6, holdout_disagreements=(won, lost))
            if not v.holdout_undecided:
                accepted += v.accepted
                break
    return accepted / draws


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--confidence', type=float, default=0.95)
    parser.add_argument('--extensions', type=int, default=2)
    parser.add_argument('--batch', type=int, default=16, help='fresh episodes per look')
    parser.add_argument('--disagree', type=float, default=0.25,
                        help='share of fresh episodes the two models disagree on')
    parser.add_argument('--draws', type=int, default=4000)
    parser.add_argument('--seed', type=int, default=3)
    args = parser.parse_args()
    shared = VerificationProtocol(holdout_confidence=args.confidence,
                                  holdout_extensions=args.extensions)
    # the same level at every look: what a shared level of (1 - c) * looks gives each look
    every = VerificationProtocol(
        holdout_confidence=1.0 - (1.0 - args.confidence) * (1 + args.extensions),
        holdout_extensions=args.extensions)
    for name, protocol in (('level shared among the looks', shared),
                           ('the level at every look', every)):
        rate = chance_acceptance(protocol, args.batch, args.disagree, args.draws, args.seed)
        print(f'holdout_confidence {args.confidence}, {1 + args.extensions} looks of '
              f'{args.batch}, {name} (each look {protocol.holdout_alpha:.4f}): a useless '
              f'candidate accepted {rate:.4f} of {args.draws} draws')


if __name__ == '__main__':
    main()
