"""Demo of the twin's stepping API: the paper's duty cycle, uncorrected, and the drift it leaves.

    .venv/bin/python -m mammobot_oc.twin [--cycles 30] [--pull-mm 1.5] [--every 10]

Starts from 20 mm of sheath and catheter, then runs the duty cycle of paper III-D
(``DutyCycleParams``: 20 deg insertion and 10 deg feed at 135 kPa abs, 15 deg retraction at 105 kPa
abs) with nothing correcting the alignment, printing the lengths and the tip-to-tip distance.
"""

from __future__ import annotations

import argparse

from ..params import DutyCycleParams
from . import ActuatorPositions, Twin, load_twin_params


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=30)
    parser.add_argument("--pull-mm", type=float, default=1.5, help="tendon pull held (mm)")
    parser.add_argument("--every", type=int, default=10, help="print every N cycles")
    args = parser.parse_args(argv)
    dc, params = DutyCycleParams(), load_twin_params()
    drive = params.drive
    twin = Twin(params)
    twin.reset()
    insert, channel = 0.02 / drive.insert_per_rad, 0.04 / drive.channel_per_rad
    tendon = args.pull_mm * 1e-3 / drive.tendon_per_rad
    twin.step(ActuatorPositions(insert, 0.0, channel), dc.p_high_gauge, 10.0)
    st = twin.step(ActuatorPositions(insert, tendon, channel), dc.p_low_gauge, 1.0)
    print(f"start: sheath {st.sheath_length * 1e3:.2f} mm, catheter {st.catheter_length * 1e3:.2f} mm")
    for cycle in range(1, args.cycles + 1):
        insert += dc.insert_step
        channel += dc.feed_step
        twin.step(ActuatorPositions(insert, tendon, channel), dc.p_high_gauge, dc.t1)
        insert -= dc.retract_step
        st = twin.step(ActuatorPositions(insert, tendon, channel), dc.p_low_gauge, dc.t2)
        if cycle % args.every == 0:
            print(f"cycle {cycle}: sheath {st.sheath_length * 1e3:.2f} mm, catheter "
                  f"{st.catheter_length * 1e3:.2f} mm, tip distance {st.tip_distance * 1e3:.2f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
