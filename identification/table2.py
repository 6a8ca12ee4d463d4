"""Reproduce Table II and Fig. 5 of the paper on the shipped dataset (or --data FILE.csv).

    python identification/table2.py                       # settings from identification/table2.yaml
    python identification/table2.py --data my_rig.csv     # the same study on your own data

A thin wrapper over ``mammobot-oc identify --config identification/table2.yaml``; all logic lives
in :mod:`mammobot_oc.identification.study`.
"""

import sys
from pathlib import Path

from mammobot_oc.cli import main

if __name__ == "__main__":
    config = Path(__file__).with_name("table2.yaml")
    sys.exit(main(["identify", "--config", str(config), *sys.argv[1:]]))
