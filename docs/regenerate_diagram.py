"""Redraw Fig. 3-1 from the live interconnection: docs/fig-3-1.svg and docs/fig-3-1.mmd.

The picture is the loop of ``mrcontrol.build_loop(Scenario())`` as its ``connect_map`` wires it, drawn
with matplotlib (:func:`mrcontrol.drawing.diagram_svg` with ``engine="matplotlib"``, so the file does
not depend on whether Graphviz is installed) and written deterministically. The SVG carries the SHA-256
of the loop's DOT text; ``tests/test_drawing.py`` fails when the loop changes and this script has not
been run again.

Run:  python docs/regenerate_diagram.py [--out FOLDER]   (default: the folder of this script)
"""

import argparse
from pathlib import Path

import mrcontrol as mr
from mrcontrol._io import write_text
from mrcontrol.drawing import diagram_mermaid, diagram_svg


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent,
                        help="folder to write fig-3-1.svg and fig-3-1.mmd into (default: docs/)")
    args = parser.parse_args(argv)
    loop = mr.build_loop(mr.Scenario())
    args.out.mkdir(parents=True, exist_ok=True)
    for name, text in (("fig-3-1.svg", diagram_svg(loop, engine="matplotlib")),
                       ("fig-3-1.mmd", diagram_mermaid(loop))):
        write_text(args.out / name, text)
        print(f"wrote {args.out / name}")


if __name__ == "__main__":
    main()
