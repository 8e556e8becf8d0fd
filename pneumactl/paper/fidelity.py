"""`pneumactl paper check --json | python -m pneumactl.paper.fidelity > docs/fidelity.md`."""

import json
import sys

from .check import fidelity_markdown

if __name__ == "__main__":
    sys.stdout.write(fidelity_markdown(json.load(sys.stdin)))
