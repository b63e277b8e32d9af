"""Write docs/foxglove-layout.json, the Foxglove layout of a live railvib graph.

Usage::

    python scripts/foxglove_layout.py [OUT]      (default docs/foxglove-layout.json)

Built with the layout types of ``foxglove-sdk`` (``foxglove.layouts``), so that panel and
field names are those of the SDK's layout schema. For the receivers of the default scenario
(soft_passenger: geophone_00m/08m/16m/32m); other receiver names need the series edited.

Panels: the geophone velocity per receiver (peak |v| of each 0.1 s block, mm/s, from a user
script over ``geophones/velocity``), the band levels of the last pass-by (``octave_bands``,
final results only, one series per receiver against the band centre), the metrics
(``metrics``, latest message) and the receivers as a point cloud coloured by overall level
(``geophones/levels`` in the track frame), and the DAS fibre's waterfall (``das/waterfall``,
an image, when ``das.enabled``).
"""

import sys
from pathlib import Path

RECEIVERS = ("geophone_00m", "geophone_08m", "geophone_16m", "geophone_32m")

SCRIPT = """\
// Peak |v| per receiver of each geophone block (GeophoneArray: velocities row-major
// (samples, receivers), m/s, z up), in mm/s: one point per block to plot per receiver.
import { Input } from "./types.ts";

type Output = { peak_mm_s: number[]; receiver_names: string[] };

export const inputs = ["/geophones/velocity"];
export const output = "/studio_script/geophone_peaks";

export default function script(event: Input<"/geophones/velocity">): Output {
  const m = event.message;
  const n = m.receiver_names.length;
  const peak: number[] = new Array(n).fill(0);
  for (let i = 0; i < m.velocities.length; i++) {
    const j = i % n;
    peak[j] = Math.max(peak[j], Math.abs(m.velocities[i]) * 1e3);
  }
  return { peak_mm_s: peak, receiver_names: m.receiver_names };
}
"""


def build():
    """Return the layout (a ``foxglove.layouts.Layout``)."""
    import foxglove.layouts as fl
    peaks = fl.PlotPanel(
        title="Geophone velocity per receiver: peak |v| per block, mm/s",
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=f"/studio_script/geophone_peaks.peak_mm_s[{j}]",
                                 label=name) for j, name in enumerate(RECEIVERS)],
            show_legend=True, x_axis_val="timestamp", y_axis_label="mm/s"))
    final = "{running==false}"
    bands = fl.PlotPanel(
        title="One-third octave band levels of the last pass-by, dB re 1e-9 m/s",
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(
                value=f'/octave_bands{{receiver=="{name}"}}{final}.levels[:]',
                x_value_path=f'/octave_bands{{receiver=="{name}"}}{final}.frequencies[:]',
                label=name) for name in RECEIVERS],
            x_axis_val="currentCustom",
            x_axis_path=fl.PlotXAxisPath(value=f"/octave_bands{final}.frequencies[:]"),
            x_axis_label="band centre, Hz", y_axis_label="dB re 1e-9 m/s",
            show_legend=True))
    metrics = fl.TablePanel(title="Metrics of the last pass-by (PPV, rms, VDV)",
                            config=fl.TableConfig(topic_path="/metrics"))
    cloud = fl.ThreeDeePanel(
        title="Receivers, coloured by overall level (dB re 1e-9 m/s)",
        config=fl.ThreeDeeConfig(
            follow_tf="track",
            topics={"/geophones/levels": fl.BaseRendererPointCloudTopicSettings(
                visible=True, point_size=12.0, color_mode="colormap", color_field="level",
                color_map="turbo")}))
    # the DAS fibre (das.enabled): ground_propagation's waterfall image, rows time (newest
    # at the bottom), columns channels along the fibre, 40-140 dB re 1e-9 1/s as 0-255
    waterfall = fl.ImagePanel(
        title="DAS waterfall: strain rate, last 10 s (rows) x channels along the fibre",
        config=fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic="/das/waterfall")))
    left = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=peaks), fl.SplitItem(content=bands),
        fl.SplitItem(content=waterfall)])
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=cloud), fl.SplitItem(content=metrics)])
    return fl.Layout(
        content=fl.SplitContainer(direction="row", items=[
            fl.SplitItem(proportion=3, content=left), fl.SplitItem(proportion=2, content=right)]),
        user_scripts={"geophone_peaks": fl.UserScript(name="Geophone peaks per receiver",
                                                      source_code=SCRIPT)})


def main(argv=None):
    """Write the layout JSON (indented) to ``argv[0]`` or docs/foxglove-layout.json."""
    import json
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(__file__).resolve().parents[1] / "docs" / \
        "foxglove-layout.json"
    text = json.dumps(json.loads(build().to_json()), indent=2) + "\n"
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
