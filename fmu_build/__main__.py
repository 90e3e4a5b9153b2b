"""``python -m fmu_build``: build the FMUs, or regenerate the README interface sections."""
import argparse

from . import build_fmus, build_native_fmus, update_readmes

ap = argparse.ArgumentParser(prog="python -m fmu_build", description=(__doc__ or "").splitlines()[0])
ap.add_argument("-o", "--out-dir", default="fmus")
ap.add_argument("-f", "--force", action="store_true", help="rebuild even if up to date")
ap.add_argument("--readme", action="store_true", help="only regenerate the README interface sections")
ap.add_argument("--native", action="store_true",
                help="also the native vehicle FMUs (vehicle-native.fmu, vehicle-native-fmi3.fmu; zig for the "
                     "platforms other than the host's)")
args = ap.parse_args()
if args.readme:
    for path in update_readmes():
        print("wrote", path)
else:
    for k, v in build_fmus(args.out_dir, args.force).items():
        print(k, v)
    if args.native:
        for k, v in build_native_fmus(args.out_dir, args.force, log=print).items():
            print(k, v)
