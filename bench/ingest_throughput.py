"""Ingest throughput and peak memory on generated PoseStamped bags.

Writes an N-message ``geometry_msgs/PoseStamped`` ROS2 MCAP file and ROS1 bag,
then times, each in a fresh process (so peak RSS is per measurement):

* bare loops: rosbags ``AnyReader`` raw iteration, the same with
  ``reader.deserialize`` per message (what a hand-written ingest does), and for
  MCAP the ``mcap`` package's ``iter_messages`` (raw) and ``mcap_ros2`` decoded;
* ``load_demos`` (read + normalise + resample) and ``ingest_sources`` (also
  hashes the source and writes the LeRobot store).

``ratio`` is lieskill's time over the rosbags iterate+deserialize loop; ``+MB`` is
the peak RSS growth over the process after its imports (torch alone is ~300 MB).

Memory: the same pose stream is also written with a bulky distractor topic (the
file grows, the demo does not) to show that peak memory follows the demo, not
the file.

    python bench/ingest_throughput.py                 # 10^6 messages
    python bench/ingest_throughput.py --messages 100000
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

RATE_HZ = 100.0
POSE = "geometry_msgs/msg/PoseStamped"


def write_bag(path: Path, kind: str, n: int, distractor_bytes: int = 0) -> Path:
    """N PoseStamped on /pose at 100 Hz; optionally a /blob topic of large messages."""
    ts = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    ser = ts.serialize_ros1 if kind == "ros1" else ts.serialize_cdr
    PS, H = ts.types[POSE], ts.types["std_msgs/msg/Header"]
    T, P = ts.types["builtin_interfaces/msg/Time"], ts.types["geometry_msgs/msg/Pose"]
    Pt, Q = ts.types["geometry_msgs/msg/Point"], ts.types["geometry_msgs/msg/Quaternion"]
    U8 = ts.types["std_msgs/msg/UInt8MultiArray"]
    Lay = ts.types["std_msgs/msg/MultiArrayLayout"]
    writer = Writer1(path) if kind == "ros1" else Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP)
    s = np.linspace(0, 1, n)
    xyz = np.stack([np.sin(6 * s), np.cos(4 * s), s], 1)
    half = 0.5 * (3 * s)
    quat = np.stack([np.sin(half), 0 * s, 0 * s, np.cos(half)], 1)
    t0 = 1_700_000_000_000_000_000
    step = round(1e9 / RATE_HZ)
    blob_every = 100
    with writer:
        hdr = {"seq": 0} if kind == "ros1" else {}
        c = writer.add_connection("/pose", POSE, typestore=ts)
        cb = writer.add_connection("/blob", "std_msgs/msg/UInt8MultiArray", typestore=ts)
        payload = np.zeros(distractor_bytes, dtype=np.uint8)
        blob = ser(U8(layout=Lay(dim=[], data_offset=0), data=payload), U8.__msgtype__)
        for i in range(n):
            t = t0 + i * step
            stamp = T(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)
            x, y, z = xyz[i]
            qx, qy, qz, qw = quat[i]
            pose = P(position=Pt(x=x, y=y, z=z), orientation=Q(x=qx, y=qy, z=qz, w=qw))
            msg = PS(header=H(**hdr, stamp=stamp, frame_id="world"), pose=pose)
            writer.write(c, t, ser(msg, POSE))
            if distractor_bytes and i % blob_every == 0:
                writer.write(cb, t + 1, blob)
    if kind != "ros1":  # use the bare .mcap storage file
        return next(path.glob("*.mcap"))
    return path


def child(mode: str, path: Path, out: Path) -> dict[str, float]:
    """Run one measurement in this process (imports happen before the clock starts)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    from lieskill.schemas.ingest import IngestOptions
    from lieskill.stages.ingest import ingest_sources, load_demos

    base_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    t = time.perf_counter()
    n = 0
    if mode in ("rosbags-raw", "rosbags-deserialize"):
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
            conns = [x for x in r.connections if x.topic == "/pose"]
            deser = mode == "rosbags-deserialize"
            for conn, _, raw in r.messages(connections=conns):
                if deser:
                    r.deserialize(raw, conn.msgtype)
                n += 1
    elif mode == "mcap-raw":
        with path.open("rb") as fh:
            for _ in make_reader(fh).iter_messages(topics=["/pose"]):
                n += 1
    elif mode == "mcap-ros2-decoded":
        with path.open("rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _ in reader.iter_decoded_messages(topics=["/pose"]):
                n += 1
    else:
        opts = IngestOptions(topic="/pose")
        if mode == "lieskill-load_demos":
            n = len(load_demos([path], opts)[0])
        else:
            n = ingest_sources([path], opts, out).demos[0].frames
    seconds = time.perf_counter() - t
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"seconds": seconds, "items": n, "peak_rss_mb": peak_mb, "base_rss_mb": base_mb}


def measure(mode: str, path: Path, tmp: Path) -> dict[str, float]:
    out = tmp / f"store-{mode}"
    cmd = [sys.executable, __file__, "--child", mode, str(path), str(out)]
    res = subprocess.run(cmd, check=True, capture_output=True, text=True)
    shutil.rmtree(out, ignore_errors=True)
    result: dict[str, float] = json.loads(res.stdout.strip().splitlines()[-1])
    return result


def main() -> None:
    """Generate the bags, run the measurements, print a table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--messages", type=int, default=1_000_000)
    ap.add_argument("--distractor-kb", type=int, default=200, help="size of each /blob message")
    ap.add_argument("--child", nargs=3, metavar=("MODE", "PATH", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        mode, path, out = args.child
        print(json.dumps(child(mode, Path(path), Path(out))))
        return
    n = args.messages
    tmp = Path(tempfile.mkdtemp(prefix="lieskill-bench-"))
    try:
        print(f"# {n} PoseStamped messages at {RATE_HZ:g} Hz; one process per measurement")
        print(f"{'file':<24}{'size MB':>9}  {'loop':<22}{'s':>8}{'msg/s':>12}{'ratio':>7}"
              f"{'peak MB':>9}{'+MB':>6}")  # fmt: skip
        for kind, label in (("mcap", "ROS2 .mcap"), ("ros1", "ROS1 .bag")):
            t = time.perf_counter()
            path = write_bag(tmp / (f"p_{kind}" + (".bag" if kind == "ros1" else "")), kind, n)
            write_s = time.perf_counter() - t
            size = path.stat().st_size / 2**20
            modes = ["rosbags-raw", "rosbags-deserialize"]
            if kind == "mcap":
                modes += ["mcap-raw", "mcap-ros2-decoded"]
            modes += ["lieskill-load_demos", "lieskill-ingest+store"]
            base = None
            for mode in modes:
                r = measure(mode, path, tmp)
                if mode == "rosbags-deserialize":
                    base = r["seconds"]
                ratio = f"{r['seconds'] / base:.2f}" if base and mode.startswith("lieskill") else ""
                print(f"{label:<24}{size:>9.1f}  {mode:<22}{r['seconds']:>8.2f}"
                      f"{n / r['seconds']:>12,.0f}{ratio:>7}{r['peak_rss_mb']:>9.0f}"
                      f"{r['peak_rss_mb'] - r['base_rss_mb']:>6.0f}")  # fmt: skip
            print(f"{label:<24}{'':>9}  (written in {write_s:.1f} s)")
        # memory follows the demo, not the file: same poses plus a bulky distractor topic
        m = max(n // 10, 1000)
        print(f"# memory: {m} poses, without and with a /blob topic "
              f"({args.distractor_kb} kB every 100 poses)")  # fmt: skip
        for kind in ("mcap", "ros1"):
            for extra in (0, args.distractor_kb * 1024):
                name = f"m_{kind}_{extra}" + (".bag" if kind == "ros1" else "")
                path = write_bag(tmp / name, kind, m, distractor_bytes=extra)
                r = measure("lieskill-load_demos", path, tmp)
                size = path.stat().st_size / 2**20
                grow = r["peak_rss_mb"] - r["base_rss_mb"]
                print(f"{kind:<6} file {size:>8.1f} MB  peak RSS {r['peak_rss_mb']:>6.0f} MB "
                      f"(+{grow:.0f} MB over the imports, {r['seconds']:.2f} s)")  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
