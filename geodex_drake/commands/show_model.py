"""``geodex-drake show-model``: writes a Meshcat picture (a standalone HTML file) of the
Allegro hand on the FR3 arm over the table, with one of the paper's objects on the table
(geodex_drake.models.show)."""

from geodex_drake.models.catalog import OBJECTS
from geodex_drake.models.show import WriteSceneHtml


def add_arguments(parser) -> None:
    parser.add_argument("--html", metavar="FILE", default="geodex_scene.html",
                        help="the HTML file to write (default: %(default)s)")
    parser.add_argument("--object", metavar="NAME", default="wrench", choices=OBJECTS,
                        help="object on the table: %(choices)s (default: %(default)s)")


def run(args) -> int:
    path = WriteSceneHtml(args.html, object_name=args.object)
    print(f"wrote {path}")
    return 0
