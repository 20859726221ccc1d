"""Bags of drdmp_interfaces messages: recorded by the recorder node from another process, read
back by the project's reader and by rosbags (types built only from the bag's own schemas), beside
a JSON std_msgs/String topic as today's bags carry."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bag_processes import finish, start_python_file, start_recorder, wait_for_messages
from interface_processes import plain
from test_bag import independent_typestore
from test_bag_messages import same_fields

from drdmp_ros._env import ros_environment
from drdmp_ros.bag import BagReader, bag_info, message_definition, type_description_hash

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
NAMES = ["DmpSpec", "RolloutRequest", "RolloutResult", "ScoreRequest", "RewardTerms",
         "UpdateInfo", "LearnerProgress", "FoldScript", "LearnerSettings"]
TYPES = [f"drdmp_interfaces/msg/{n}" for n in NAMES]
COUNT = 3


def _share() -> Path:
    from drdmp_ros.bag._msgdefs import find_share_dir

    share = find_share_dir("drdmp_interfaces")
    assert share is not None, "drdmp_interfaces is not installed (make setup)"
    return share


def test_full_definitions_of_the_typed_messages_are_the_installed_msg_files():
    share = _share()
    req = message_definition("drdmp_interfaces/msg/RolloutRequest")
    assert req.encoding == "ros2msg"
    sep = "\n" + "=" * 80 + "\n"
    parts = req.text.split(sep)
    assert parts[0] == (share / "msg" / "RolloutRequest.msg").read_text()
    dmp_spec = (share / "msg" / "DmpSpec.msg").read_text()
    assert parts[1] == "MSG: drdmp_interfaces/DmpSpec\n" + dmp_spec
    assert len(parts) == 2
    res = message_definition("drdmp_interfaces/msg/RolloutResult").text.split(sep)
    assert [p.splitlines()[0] for p in res[1:]] == ["MSG: builtin_interfaces/Duration",
                                                     "MSG: builtin_interfaces/Time"]
    prog = message_definition("drdmp_interfaces/msg/LearnerProgress").text.split(sep)
    assert [p.splitlines()[0] for p in prog[1:]] == ["MSG: drdmp_interfaces/UpdateInfo"]
    settings = message_definition("drdmp_interfaces/msg/LearnerSettings").text.split(sep)
    assert settings[1] == ("MSG: drdmp_interfaces/FoldScript\n"
                           + (share / "msg" / "FoldScript.msg").read_text())
    assert len(settings) == 2
    # the type hash rosidl generated for the type (the graph's topic_type_hash)
    data = json.loads((share / "msg" / "RolloutRequest.json").read_text())
    expected = next(h["hash_string"] for h in data["type_hashes"]
                    if h["type_name"] == "drdmp_interfaces/msg/RolloutRequest")
    assert type_description_hash("drdmp_interfaces/msg/RolloutRequest") == expected
    assert expected.startswith("RIHS01_")


def test_recorder_records_typed_messages_that_both_readers_read_back(tmp_path):
    from rosbags.rosbag2 import Reader as RosbagsReader

    bag = tmp_path / "bag"
    topics = ["/drdmp_test/" + n for n in NAMES] + ["/drdmp_test/json"]
    recorder = start_recorder(topics, bag)
    publisher = start_python_file(HERE / "interface_processes.py", "publish", "--seed", "5",
                                  "--count", str(COUNT), "--json", "--types", *TYPES)
    total = COUNT * len(topics)
    try:
        recorded = wait_for_messages(bag, total, timeout=90)
    finally:
        try:
            rec_log = finish(recorder, signal.SIGINT)
        finally:  # never leave a latched publisher behind on this domain
            pub_log = finish(publisher, signal.SIGINT)
    assert recorded == total, rec_log + pub_log
    assert recorder.returncode == 0, rec_log
    sent: dict[str, list] = {}
    for line in pub_log.splitlines():
        if line.startswith("{"):
            e = json.loads(line)
            if e["event"] == "published":
                sent.setdefault(e["topic"], []).append(e["msg"])
    assert sorted(sent) == sorted(topics) and all(len(v) == COUNT for v in sent.values())

    # the project's reader: the generated classes, field for field, in publishing order
    reader = BagReader(bag)
    assert reader.complete and bag_info(bag)["problems"] == []
    ours: dict[str, list] = {}
    for topic, type_name, _, msg in reader.messages():
        ours.setdefault(topic, []).append(msg)
        assert type_name == ("std_msgs/msg/String" if topic.endswith("json")
                             else f"drdmp_interfaces/msg/{topic.rsplit('/', 1)[1]}")
    for topic in topics:
        assert [plain(m) for m in ours[topic]] == sent[topic], topic
    info = reader.topics()["/drdmp_test/RolloutRequest"]
    assert info.type_description_hash == type_description_hash(
        "drdmp_interfaces/msg/RolloutRequest")
    assert json.loads(ours["/drdmp_test/json"][1].data)["rollout_id"] == "e0000-k01"

    # rosbags, with only the bag's schemas: the same values
    with RosbagsReader(bag) as rb:
        assert {c.topic: c.msgtype for c in rb.connections}["/drdmp_test/LearnerProgress"] == \
            "drdmp_interfaces/msg/LearnerProgress"
        store = independent_typestore(rb)
        index = dict.fromkeys(topics, 0)
        for conn, _, raw in rb.messages():
            obj = store.deserialize_cdr(raw, conn.msgtype)
            same_fields(ours[conn.topic][index[conn.topic]], obj, conn.topic)
            index[conn.topic] += 1
    assert index == dict.fromkeys(topics, COUNT)


BLOCK = """
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] == 'drdmp_interfaces':
            raise ImportError('blocked for this test: ' + name)
sys.meta_path.insert(0, _Block())
"""

DUMP = """
import json, sys
from drdmp_ros.bag import BagReader
try:
    import drdmp_interfaces
    sys.exit('drdmp_interfaces importable: the block did not work')
except ImportError:
    pass

def plain(v):
    if hasattr(v, '__slots__') and not isinstance(v, (list, tuple, str, bytes)):
        return {k: plain(getattr(v, k)) for k in v.__slots__}
    if isinstance(v, float):
        return v.hex()
    if isinstance(v, bytes):
        return list(v)
    if hasattr(v, 'tolist'):
        return plain(v.tolist())
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    return v

for topic, type_name, _, msg in BagReader(sys.argv[1]).messages():
    print(json.dumps({'topic': topic, 'type': type_name, 'msg': plain(msg)}))
"""


def test_typed_bags_read_without_the_interfaces_installed(tmp_path):
    """Where drdmp_interfaces is not built (another computer), the reader decodes the typed
    messages from the bag's own full definitions, with the same values."""
    import random

    from interface_processes import fill, message_class

    from drdmp_ros.bag import BagWriter

    rng = random.Random(3)
    written = []
    with BagWriter(tmp_path / "bag") as bag:
        for type_name in TYPES:
            msg = fill(message_class(type_name), rng)
            topic = "/t/" + type_name.rsplit("/", 1)[1]
            bag.write(topic, msg, 1_000 + len(written))
            written.append({"topic": topic, "type": type_name, "msg": plain(msg)})
    (tmp_path / "sitecustomize.py").write_text(BLOCK)
    env = ros_environment()
    env["PYTHONPATH"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", DUMP, str(tmp_path / "bag")], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    got = [json.loads(line) for line in out.stdout.splitlines()]
    assert got == written
