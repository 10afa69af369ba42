"""`jaxlm export baked.npz OUT -o level.glb`: the level and its lightmap as glTF (jaxlm.exporting)."""

from __future__ import annotations

from jaxlm.exporting import VALIDATE, export_file


def add_source_options(p) -> None:
    """The inputs `jaxlm export` and `jaxlm view` share."""
    p.add_argument("baked", help="the baked.npz that OUT was made from (its mesh and lightmap UVs)")
    p.add_argument("out", help="the OUT folder written by `jaxlm optimize`")
    p.add_argument("--identity", metavar="OUT_IDENTITY",
                   help="an identity-layout OUT of the same baked.npz (`jaxlm optimize --layout identity`) "
                        "to include for comparison (default: encode it now, unless OUT is identity)")
    p.add_argument("--no-identity", action="store_true", help="leave the identity layout out")
    p.add_argument("--validate", choices=VALIDATE, default="auto",
                   help="check the GLB with the Khronos glTF validator (node + npm gltf-validator, "
                        "installed by scripts/setup.sh): always, auto (when installed), never; a GLB "
                        "it rejects is not written (default: auto)")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export", help="write the baked level and its lightmap as a glTF 2.0 binary (.glb)",
        description="Write one GLB: the baked mesh with its lightmap UVs (TEXCOORD_1), OUT's ten "
                    "BC6H/BC7 DDS maps and indirection unchanged (MSFT_texture_dds images), the "
                    "identity layout's maps for comparison, and the JAXLM_lightmap extension that "
                    "says how they combine (docs/export.md). Written atomically, after the glTF "
                    "validator accepted it.")
    add_source_options(p)
    p.add_argument("-o", "--output", required=True, help="the .glb file to write")
    p.add_argument("--float", action="store_true",
                   help="also store the float texels (10 float32 planes of the baked atlas)")
    p.set_defaults(func=run)


def run(args) -> int:
    from jaxlm.cli import echo

    result = export_file(args.baked, args.out, args.output, identity_dir=args.identity,
                         with_identity=not args.no_identity, include_float=args.float,
                         validate=args.validate, log=echo)
    echo(f"jaxlm export: wrote {args.output} ({result.size:,} bytes; layouts: {', '.join(result.layouts)})")
    return 0
