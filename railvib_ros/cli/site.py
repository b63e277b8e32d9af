"""``railvib_site``: the console script of :mod:`railvib_ros.site.world`."""

import sys
import time as _time

import numpy as np

from railvib_ros.site.world import SiteWorld, run_site

__all__ = ["main"]


def main(argv=None):
    """``railvib_site CONFIG --duration 600 --out DIR``: a continuous site as miniSEED."""
    from railvib_ros.cli._args import ArgumentParser
    ap = ArgumentParser(
        prog="railvib_site",
        description="Compute a continuous monitoring site offline (traffic, site noise, "
                    "instruments) and write DIR/data.mseed, DIR/stations.xml, "
                    "DIR/truth.mseed, DIR/events.csv and the device records DIR/intervals.csv, "
                    "DIR/soh.csv, DIR/alarms.csv, DIR/transients/*.mseed (needs the [seismo] "
                    "extra, ObsPy); "
                    "with das.enabled: true also DIR/das.h5 (DASDAE, the [das] extra), "
                    "das_waterfall.png and das_config.yaml.")
    ap.add_argument("config", nargs="?", default=None,
                    help="scenario YAML or built-in name (default: site_demo)")
    ap.add_argument("--duration", type=float, default=600.0, help="site duration, s")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter (YAML value), e.g. site.noise=busy_urban")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    args = ap.parse_args(argv)
    from railvib_ros.config import load_scenario
    try:
        from railvib_ros.io import seismo
        seismo.require_obspy()
        from railvib_ros.cli._args import out_dir_error
        from railvib_ros.cli.predict import parse_overrides
        overrides = parse_overrides(args.set)        # YAML 1.2 numbers; one-line errors
        if out_dir_error("--out", args.out):
            raise ValueError(out_dir_error("--out", args.out))
        scn = load_scenario(args.config or "site_demo", overrides or None)
        if not (np.isfinite(args.duration) and args.duration > 0):
            raise ValueError(f"--duration = {args.duration} s must be finite and > 0")
        seismo.check_site_memory(scn, args.duration)
        site_das = None
        if scn.values["das.enabled"]:
            from railvib_ros.chain import das
            das.require_dascore()
            site_das = das.SiteDas(SiteWorld(scn, args.duration))    # checked before work

        def progress(frac, msg):
            if not args.quiet:
                print(f"[{100 * frac:5.1f} %] {msg}", file=sys.stderr, flush=True)
        t0 = _time.perf_counter()
        rec = run_site(scn, args.duration, progress)
        paths = seismo.write_site(rec, args.out)
        if site_das is not None:
            paths += das.write_das(site_das.patch(progress), args.out, scenario=scn)
        from railvib_ros.io import device
        from railvib_ros.monitoring.device import site_device_records
        paths += device.write_device_records(site_device_records(rec),
                                             str(scn.values["site.network"]),
                                             rec.start_time, args.out)
        wall = _time.perf_counter() - t0
    except KeyboardInterrupt:
        print("railvib_site: interrupted", file=sys.stderr)
        return 130
    except (ValueError, ImportError) as exc:
        print(f"railvib_site: error: {exc}", file=sys.stderr)
        return 2
    if not args.quiet:
        for p in paths:
            print(p)
        print(f"{len(rec.trains)} trains, {len(rec.channels)} channels, {args.duration:g} s "
              f"in {wall:.1f} s ({args.duration / wall:.0f}x real time)", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
