"""ROS1 bags, ROS2 bags (sqlite3 and mcap; folder and bare file) through the real writers."""

from __future__ import annotations

import sqlite3

import pytest
from ingest_writers import ROS1, ROS2, BagWriter, close, pose_msg, trajectory, write_pose_bag

from lieskill.datasets.store import read_store
from lieskill.errors import IngestError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest import ingest_sources, inspect_source, load_demos
from lieskill.stages.ingest.ros_messages import fast_pose_decoder

KINDS = ["ros1", "sqlite3", "mcap"]
TYPES = [
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry",
]


def _bag_path(tmp_path, kind):
    tmp_path.mkdir(exist_ok=True)
    return tmp_path / ("demo.bag" if kind == "ros1" else f"demo_{kind}")


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("msgtype", TYPES)
def test_pose_topics_round_trip_to_1e6(tmp_path, kind, msgtype):
    t, p, _ = trajectory(60, seed=3)
    src = write_pose_bag(_bag_path(tmp_path, kind), kind, t, p, topic="/ee", msgtype=msgtype)
    report = ingest_sources([src], IngestOptions(), tmp_path / "store")
    demo = read_store(tmp_path / "store")[0]
    assert close(demo.poses, p)
    assert demo.fps == 50 and len(demo) == 60
    assert demo.provenance.selector == "/ee"
    assert demo.provenance.source_format == "rosbag"
    assert demo.provenance.start_time_s == pytest.approx(t[0] / 1e9)
    assert len(demo.provenance.source_sha256) == 64
    assert report.demos[0].original_rate_hz == pytest.approx(50.0)


@pytest.mark.parametrize("kind", ["sqlite3", "mcap"])
def test_bare_ros2_storage_files(tmp_path, kind):
    t, p, _ = trajectory(40, seed=4)
    folder = write_pose_bag(tmp_path / "b", kind, t, p)
    bare = next(folder.glob("*.db3" if kind == "sqlite3" else "*.mcap"))
    demo = load_demos([bare], IngestOptions())[0]
    assert close(demo.poses, p)


def test_ros2_bag_without_type_definitions_uses_the_default_typestore(tmp_path):
    t, p, _ = trajectory(40, seed=5)
    folder = write_pose_bag(tmp_path / "nodefs", "sqlite3", t, p)
    db = next(folder.glob("*.db3"))
    with sqlite3.connect(db) as con:
        con.execute("DELETE FROM message_definitions")
    demo = load_demos([folder], IngestOptions())[0]
    assert close(demo.poses, p)


@pytest.mark.parametrize("kind", KINDS)
def test_gripper_from_joint_state_and_float64(tmp_path, kind):
    t, p, g = trajectory(50, seed=6)
    src = write_pose_bag(_bag_path(tmp_path / "js", kind), kind, t, p, gripper=g)
    opts = IngestOptions(gripper_topic="/joint_states", gripper_joints=("finger_a",))
    demo = load_demos([src], opts)[0]
    assert demo.gripper_names == ("finger_a",)
    assert close(demo.gripper[:, 0], g)
    assert demo.provenance.gripper_source.startswith("/joint_states")
    src2 = write_pose_bag(_bag_path(tmp_path / "f", kind), kind, t, p, gripper=g, gripper_kind="float")
    demo2 = load_demos([src2], IngestOptions(gripper_topic="/gripper"))[0]
    assert demo2.gripper_names == ("gripper",)
    assert close(demo2.gripper[:, 0], g)


def test_joint_state_needs_a_joint_name_when_ambiguous(tmp_path):
    t, p, g = trajectory(30)
    src = write_pose_bag(tmp_path / "a.bag", "ros1", t, p, gripper=g)
    with pytest.raises(IngestError, match=r"finger_a, wrist|'finger_a', 'wrist'"):
        load_demos([src], IngestOptions(gripper_topic="/joint_states"))
    with pytest.raises(IngestError, match=r"no joint 'thumb'.*finger_a"):
        load_demos([src], IngestOptions(gripper_topic="/joint_states", gripper_joints=("thumb",)))
    with pytest.raises(IngestError, match=r"no gripper topic '/nope'.*joint_states"):
        load_demos([src], IngestOptions(gripper_topic="/nope"))


def test_topic_selection_errors_list_what_is_there(tmp_path):
    t, p, _ = trajectory(30)
    path = tmp_path / "two.bag"
    with BagWriter(path, "ros1") as bw:
        for i in range(30):
            for topic in ("/a", "/b"):
                msg = pose_msg(bw.ts, "geometry_msgs/msg/PoseStamped", int(t[i]), p[i])
                bw.write(topic, "geometry_msgs/msg/PoseStamped", msg, int(t[i]))
    with pytest.raises(IngestError, match=r"two.bag: several pose topics.*/a \(PoseStamped, 30\)"):
        load_demos([path], IngestOptions())
    with pytest.raises(IngestError, match=r"no topic '/c'; pose topics: /a .*/b"):
        load_demos([path], IngestOptions(topic="/c"))
    assert close(load_demos([path], IngestOptions(topic="/b"))[0].poses, p)


def test_log_time_source(tmp_path):
    t, p, _ = trajectory(40)
    src = write_pose_bag(tmp_path / "a.bag", "ros1", t, p, extra_topic=True)
    demo = load_demos([src], IngestOptions(time_source="log"))[0]
    # log times are the stamps + 1 ms: same rate, same samples
    assert close(demo.poses, p)
    assert demo.provenance.start_time_s == pytest.approx((t[0] + 1_000_000) / 1e9)


@pytest.mark.parametrize("ros1", [True, False])
def test_fast_pose_decoder_matches_the_deserializer(ros1):
    ts = ROS1 if ros1 else ROS2
    decode = fast_pose_decoder("geometry_msgs/msg/PoseStamped", ros1)
    assert decode is not None
    _, p, _ = trajectory(9, seed=8)
    for n in range(9):  # frame_id lengths 0..8 exercise CDR alignment
        msg = pose_msg(ts, "geometry_msgs/msg/PoseStamped", 1_700_000_000_123_456_789 + n, p[n])
        msg.header.frame_id = "f" * n
        raw = (ts.serialize_ros1 if ros1 else ts.serialize_cdr)(msg, msg.__msgtype__)
        stamp, values = decode(raw)
        assert stamp == 1_700_000_000_123_456_789 + n
        assert values == tuple(p[n])


def test_inspect_lists_topics_types_counts_and_joints(tmp_path):
    t, p, g = trajectory(30)
    src = write_pose_bag(tmp_path / "a.bag", "ros1", t, p, gripper=g, extra_topic=True)
    s = inspect_source(src)
    topics = {row[0]: row for row in s.tables[0].rows}
    assert topics["/pose"][1:] == ("geometry_msgs/msg/PoseStamped", "30", "--topic")
    assert topics["/noise"][1:3] == ("std_msgs/msg/Float64", "30")
    assert s.tables[1].rows == [("/joint_states", "finger_a, wrist")]
    assert ("storage", "ROS1") in s.facts
