"""The six-task targets of decision D74, computed from its rule, with its checks.

Prints the postures (action units), their distances from the source and from the
untrained posture u0, and the targets; fails (exit 1) if a check of D74 fails or if
the committed set ``terl.config.SIX_TARGETS_TRANSFER`` is not the rule's output.  The
same table for the text-read set ``six-spec`` and for the four-target tests shows what
each rests on.

    python tools/six_task_targets.py
"""

from __future__ import annotations

import sys

from terl.analysis.transfer_geometry import (
    UNTRAINED_POSTURE,
    check_six_targets,
    derive_six_targets,
    distance,
    geometry_rows,
    posture,
    similar_step,
)
from terl.config import FOUR_TARGETS, SIX_TARGETS_SPEC, SIX_TARGETS_TRANSFER


def table(name: str, targets: dict) -> None:
    print(f"\n{name}")
    for task, xy in targets.items():
        p = posture(xy)
        print(
            f"  {task}  target ({xy[0]:+.3f}, {xy[1]:+.3f}) m  posture ({p[0]:.3f}, "
            f"{p[1]:.3f})  from u0 {distance(p, UNTRAINED_POSTURE):.3f}"
        )
    for r in geometry_rows(targets, tuple("ABCDEF")):
        print(
            f"  {r['task']} <- {r['source']}: {r['to_source']:.3f} from its source, "
            f"{r['to_untrained']:.3f} from u0 (ratio {r['to_untrained'] / r['to_source']:.1f});"
            f" nearest earlier task {r['nearest_earlier']}"
        )
    failures = check_six_targets(targets)
    print("  D74's checks: " + ("pass" if not failures else "; ".join(failures)))


def four_target_tests() -> None:
    print("\nfour-target tests (Sec. 3.2) under the same measure")
    for test, (first, second) in {"same": "AB", "similar": "CD", "different": "AD"}.items():
        a, b = posture(FOUR_TARGETS[first]), posture(FOUR_TARGETS[second])
        print(
            f"  {test}: {first} -> {second}: {distance(a, b):.3f} from the source, "
            f"{distance(b, UNTRAINED_POSTURE):.3f} from u0"
        )


def main() -> int:
    print(f"delta = the similar test's C-D posture distance = {similar_step():.4f}")
    derived = derive_six_targets()
    table("six-transfer (D74's rule)", derived)
    table("six-spec (read from the text)", SIX_TARGETS_SPEC)
    four_target_tests()
    ok = not check_six_targets(derived) and derived == SIX_TARGETS_TRANSFER
    if derived != SIX_TARGETS_TRANSFER:
        print(
            f"\nterl.config.SIX_TARGETS_TRANSFER = {SIX_TARGETS_TRANSFER} is not the rule's "
            f"output {derived}"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
