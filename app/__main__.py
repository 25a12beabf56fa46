"""``python -m wetcloth_app [SCENE] [--set KEY=VALUE ...] [--host H] [--port P]``: the same as ``wetcloth app``."""

import sys

from wetcloth.cli import main

if __name__ == "__main__":
    sys.exit(main(["app", *sys.argv[1:]]))
