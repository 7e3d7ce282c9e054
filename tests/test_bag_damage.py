"""A damaged record outside the chunks costs only itself (issue 12 item 4).

One flipped byte in the length field of the `uam_run` metadata record, or of a chunk
record, used to make `bag check` report 0 messages and `replay` refuse the file, though
every chunk and the summary index were intact. Now the reader reads a record where the
summary's index places it, goes on after a damaged record at the next indexed record or
the next whole chunk, and `bag check`, `analyze` (and so `plot`) and `replay` agree on
what the file holds.
"""

import json
import os
import struct
import subprocess
import sys

import pytest

import uam_fork
from conftest import ROOT

from uam_tools import bag

T = bag.typestore().types
TOPICS = {"/clock": "rosgraph_msgs/msg/Clock", "/chatter": "std_msgs/msg/String"}
META = {"scenario": "nominal", "controller": "stwca", "git_rev": "abc123"}


def write_bag(path, n=400):
    """A bag of many small chunks with a uam_run metadata record before the first one."""
    with bag.BagWriter(path, chunk_size=2048, metadata={"uam_run": META}) as w:
        for topic, msgtype in TOPICS.items():
            w.add_topic(topic, msgtype)
        for i in range(n):
            t = 1_000_000 * (i + 1)
            w.write_msg("/clock", T["rosgraph_msgs/msg/Clock"](
                clock=T["builtin_interfaces/msg/Time"](sec=0, nanosec=t)), t)
            w.write_msg("/chatter", T["std_msgs/msg/String"](data=f"message {i:05d}"), t)
    return path


def records(path):
    """(offset, opcode, body length) of every record of an intact file, in file order."""
    data = path.read_bytes()
    out, pos = [], 8
    while pos < len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        out.append((pos, opcode, length))
        pos += 9 + length
    return out


def first(path, opcode):
    return next(pos for pos, op, _ in records(path) if op == opcode)


def flipped(src, dst, at, mask):
    data = bytearray(src.read_bytes())
    data[at] ^= mask
    dst.write_bytes(bytes(data))
    return dst


def every_message(path, recover):
    return sorted((t, topic, bytes(raw)) for topic, _, t, raw in
                  bag.read_messages(path, recover=recover))


@pytest.fixture(scope="module")
def intact(tmp_path_factory):
    path = write_bag(tmp_path_factory.mktemp("damage") / "intact.mcap")
    report = bag.check(path)
    assert report.readable and report.chunk_count > 10
    return path, report, every_message(path, recover=False)


METADATA, CHUNK, MESSAGE_INDEX = 0x0C, 0x06, 0x07


@pytest.mark.parametrize("opcode", [METADATA, CHUNK], ids=["uam_run metadata", "first chunk"])
@pytest.mark.parametrize("byte,mask", [(0, 0x01), (0, 0x80), (2, 0x10), (7, 0x40)],
                         ids=["low bit", "low byte", "third byte", "top byte"])
def test_flipped_length_byte_in_a_complete_file(intact, tmp_path, opcode, byte, mask):
    path, good, messages = intact
    at = first(path, opcode)
    damaged = flipped(path, tmp_path / "damaged.mcap", at + 1 + byte, mask)
    report = bag.check(damaged)
    assert not report.readable and f"at byte {at}" in report.error and "\n" not in report.error
    # the summary's index says where the record is and how long: nothing else is lost
    assert report.messages == good.messages and report.chunk_count == good.chunk_count
    assert report.metadata["uam_run"] == META
    assert every_message(damaged, recover=True) == messages
    assert every_message(damaged, recover=False) == messages
    with bag.BagReader(damaged) as reader:
        assert len(list(reader.chunk_messages())) == len(messages)
    meta = bag.info(damaged)
    assert meta["metadata"]["uam_run"] == META and meta["message_count"] == len(messages)


def cut_before_summary(src, dst):
    """The file as a writer killed before close leaves it: no summary, no footer."""
    data = src.read_bytes()
    end = max(pos + 9 + length for pos, op, length in records(src) if op == MESSAGE_INDEX)
    dst.write_bytes(data[:end])
    return dst


@pytest.mark.parametrize("byte,mask", [(0, 0x01), (0, 0x80), (7, 0x40)])
def test_metadata_damaged_in_a_file_without_summary_costs_only_itself(intact, tmp_path,
                                                                      byte, mask):
    path, _, messages = intact
    cut = cut_before_summary(path, tmp_path / "cut.mcap")
    whole = bag.check(cut)
    assert whole.message_count == len(messages) and "uam_run" in whole.metadata
    at = first(path, METADATA)
    damaged = flipped(cut, tmp_path / "damaged.mcap", at + 1 + byte, mask)
    report = bag.check(damaged)
    assert report.messages == whole.messages and report.chunk_count == whole.chunk_count
    assert "uam_run" not in report.metadata  # that record, and only that one, is lost
    assert f"byte {at}" in report.error and "found by its CRC" in report.error
    assert every_message(damaged, recover=True) == messages


@pytest.mark.parametrize("byte,mask", [(0, 0x01), (0, 0x80), (2, 0x10), (7, 0x40)])
def test_chunk_length_damaged_in_a_file_without_summary(intact, tmp_path, byte, mask):
    path, _, messages = intact
    cut = cut_before_summary(path, tmp_path / "cut.mcap")
    at = first(path, CHUNK)
    damaged = flipped(cut, tmp_path / "damaged.mcap", at + 1 + byte, mask)
    report = bag.check(damaged)
    assert f"chunk record at byte {at}: its length field is damaged" in report.error
    assert report.message_count == len(messages) and report.metadata["uam_run"] == META
    assert every_message(damaged, recover=True) == messages


def test_damaged_message_index_costs_no_message(intact, tmp_path):
    path, good, messages = intact
    at = first(path, MESSAGE_INDEX)
    for src in (path, cut_before_summary(path, tmp_path / "cut.mcap")):
        damaged = flipped(src, tmp_path / "damaged.mcap", at + 1, 0x55)
        report = bag.check(damaged)
        assert not report.readable and f"byte {at}" in report.error
        assert report.message_count == len(messages), src.name
        assert every_message(damaged, recover=True) == messages


def uam(*args):
    env = {**os.environ, "PYTHONPATH": f"{ROOT}/src/uam_core:{ROOT}/src/uam_tools"}
    return uam_fork.run(args, cwd=ROOT, env=env, timeout=300)  # a child of its server


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A bag of a uam batch run, and what `bag check` and `analyze` say of it intact."""
    d = tmp_path_factory.mktemp("recorded")
    path = d / "run.mcap"
    r = uam("batch", "--duration", "0.4", "--record", str(path), "--out", str(d / "run.csv"))
    assert r.returncode == 0, r.stderr
    check = json.loads(uam("bag", "check", str(path), "--json").stdout)
    analysis = json.loads(uam("analyze", str(path), "--json").stdout)
    return path, check, analysis


@pytest.mark.parametrize("opcode", [METADATA, CHUNK], ids=["uam_run metadata", "first chunk"])
def test_the_commands_agree_on_a_damaged_run(recorded, tmp_path, opcode, domain):
    path, good, analysis = recorded
    damaged = flipped(path, tmp_path / "damaged.mcap", first(path, opcode) + 1, 0x01)
    r = uam("bag", "check", str(damaged), "--json")
    assert r.returncode == 1  # damaged, not intact
    report = json.loads(r.stdout)
    assert report["messages"] == good["messages"] and report["metadata"] == good["metadata"]
    r = uam("analyze", str(damaged), "--json")
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    for key in ("samples", "pos_rmse", "rot_rmse", "scenario", "controller"):
        assert got[key] == analysis[key], key
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    r = subprocess.run([sys.executable, "-m", "uam_tools.entry", "replay", str(damaged),
                        "--rate", "1000", "--wait", "0"], capture_output=True, text=True,
                       cwd=ROOT, env={**env, "PYTHONPATH": f"{ROOT}/src/uam_core:"
                                                           f"{ROOT}/src/uam_tools"},
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"replayed {report['message_count']} messages" in r.stdout
