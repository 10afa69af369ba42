"""`jaxlm view baked.npz OUT -o DIR`: a self-contained WebGL2 viewer (jaxlm.viewer)."""

from __future__ import annotations

from jaxlm.cli.export import add_source_options
from jaxlm.cli.render import parse_size


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "view", help="write a self-contained WebGL2 viewer of an OUT folder (index.html + level.glb)",
        description="Write DIR/index.html and DIR/level.glb (jaxlm export's GLB with the float "
                    "texels): open index.html in a browser, from the folder or a static server, no "
                    "network needed. It uploads the BC6H/BC7 blocks through "
                    "EXT_texture_compression_bptc and samples them with the shipped "
                    "jaxlm/runtime/lightmap.glsl; views: original float, identity BC, optimized, "
                    "difference; hq/lq; orbit/fly camera; the bytes of what is shown.")
    add_source_options(p)
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="the viewer folder, replaced atomically (new, empty or an earlier viewer)")
    p.add_argument("--size", default="512x512",
                   help="canvas size WxH; the page's exposure is `jaxlm render`'s at this size and "
                        "the default camera (default: 512x512)")
    p.add_argument("--camera", metavar="EX,EY,EZ,TX,TY,TZ[,FOV]",
                   help="where the page opens, as in `jaxlm render --camera` (default: render's camera)")
    p.add_argument("--force", action="store_true", help="replace a folder that is not an earlier viewer")
    p.set_defaults(func=run)


def run(args) -> int:
    from jaxlm.cli import echo
    from jaxlm.rendering import parse_camera
    from jaxlm.viewer import view_file

    result = view_file(args.baked, args.out, args.output, identity_dir=args.identity,
                       with_identity=not args.no_identity, size=parse_size(args.size),
                       camera=parse_camera(args.camera) if args.camera else None, force=args.force,
                       validate=args.validate, log=echo)
    echo(f"jaxlm view: wrote {result.path}/index.html (open it in a browser)")
    return 0
