"""The reading layer on bags other writers wrote (the mcap library, rosbags), in every layout a
user brings: each checked against what the test itself wrote, message for message."""

import pathlib
import subprocess

import pytest
from tli_common.bag_reader import BagError, BagReader

from bag_fixtures import (messages, single_file, T0, write_disagreeing, write_mcap,
                          write_mcap_ros2, write_rosbags, write_split, Written)
from tli_bringup.graph import executable


def _mcap(**kwargs):
    def make(tmp: pathlib.Path, written):
        path = tmp / 'x.mcap'
        write_mcap(path, written, **kwargs)
        return path
    return make


def _mcap_ros2(compression: str):
    def make(tmp: pathlib.Path, written):
        write_mcap_ros2(tmp / 'x.mcap', written, compression=compression, chunk_size=300)
        return tmp / 'x.mcap'
    return make


def _rosbags(storage: str, single: bool = False, compression: str = 'none'):
    def make(tmp: pathlib.Path, written):
        path = tmp / f'rb_{storage}'
        write_rosbags(path, written, storage, compression)
        return single_file(path) if single else path
    return make


def _split(metadata: bool):
    def make(tmp: pathlib.Path, written):
        write_split(tmp / 'split', written, files=3, metadata=metadata)
        return tmp / 'split'
    return make


def _disagreeing(tmp: pathlib.Path, written):
    write_disagreeing(tmp / 'disagree', written)
    return tmp / 'disagree'


LAYOUTS = {
    'mcap zstd chunks': _mcap(compression='zstd'),
    'mcap lz4 small chunks': _mcap(compression='lz4', chunk_size=200),
    'mcap uncompressed': _mcap(compression='none', chunk_size=500),
    'mcap unchunked': _mcap(chunked=False),
    'mcap no summary': _mcap(summary=False, chunk_size=300),
    'mcap unchunked no summary': _mcap(chunked=False, summary=False),
    'mcap no message index': _mcap(message_index=False, chunk_size=300),
    'mcap no recorded qos': _mcap(qos=False),
    'mcap-ros2-support zstd': _mcap_ros2('zstd'),
    'mcap-ros2-support lz4': _mcap_ros2('lz4'),
    'rosbags mcap directory': _rosbags('mcap'),
    'rosbags sqlite3 directory': _rosbags('sqlite3'),
    'rosbags single mcap file': _rosbags('mcap', single=True),
    'rosbags single db3 file': _rosbags('sqlite3', single=True),
    'rosbags mcap, files compressed': _rosbags('mcap', compression='file'),
    'rosbags sqlite3, messages compressed': _rosbags('sqlite3', compression='message'),
    'split directory': _split(metadata=True),
    'split directory without metadata.yaml': _split(metadata=False),
    'metadata.yaml disagreeing with the file': _disagreeing,
}


def _by_topic(written):
    out: dict[str, list[Written]] = {}
    for w in written:
        out.setdefault(w.topic, []).append(w)
    return out


@pytest.mark.parametrize('layout', LAYOUTS)
def test_every_layout_reads_every_message_in_time_order(tmp_path, layout):
    written = messages(60, uninstalled=True)
    path = LAYOUTS[layout](tmp_path, written)
    with BagReader(path) as bag:
        assert bag.message_count == len(written)
        assert (bag.start_ns, bag.end_ns) == (written[0].stamp, written[-1].stamp)
        expected = _by_topic(written)
        assert {c.topic: c.count for c in bag.connections} == {
            t: len(ws) for t, ws in expected.items()}
        assert {c.topic: c.msgtype for c in bag.connections} == {
            t: ws[0].msgtype for t, ws in expected.items()}
        assert all(c.serialization_format == 'cdr' for c in bag.connections)
        got = [Written(c.topic, c.msgtype, stamp, bytes(data)) for c, stamp, data in
               bag.messages()]
        assert got == written                          # the same bytes, in time order
        # a time range and a selection, by the messages' own times
        chatter = [c for c in bag.connections if c.topic == '/chatter']
        start, stop = written[10].stamp, written[40].stamp
        want = [w for w in written if w.topic == '/chatter' and start <= w.stamp < stop]
        assert [(s, bytes(d)) for _, s, d in bag.messages(chatter, start, stop)] == \
            [(w.stamp, w.data) for w in want]
        assert sorted(s for _, s in bag.stamps(chatter, start, stop)) == \
            [w.stamp for w in want]
        assert bag.counts(chatter, start, stop) == {chatter[0].id: len(want)}


def test_a_file_without_summary_is_read_front_to_back_and_said(tmp_path):
    written = messages(30)
    write_mcap(tmp_path / 'x.mcap', written, summary=False)
    with BagReader(tmp_path / 'x.mcap') as bag:
        assert not bag.files[0].indexed
        assert any('no summary' in n for n in bag.notes)
        assert [s for _, s, _ in bag.messages()] == [w.stamp for w in written]


def test_an_unindexed_file_whose_times_go_back_is_read_in_time_order(tmp_path):
    written = messages(30)
    shuffled = written[10:] + written[:10]        # as a recorder of two streams may write
    write_mcap(tmp_path / 'x.mcap', shuffled, summary=False)
    with BagReader(tmp_path / 'x.mcap') as bag:
        assert [bytes(d) for _, _, d in bag.messages()] == [w.data for w in written]
        assert any('go back' in n for n in bag.notes)


def test_a_torn_file_reads_up_to_the_torn_record_and_says_so(tmp_path):
    written = messages(40)
    path = tmp_path / 'x.mcap'
    write_mcap(path, written, chunked=False, summary=False)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) * 2 // 3])     # the writer died mid-file
    with BagReader(path) as bag:
        readable = bag.message_count
        assert 0 < readable < len(written)
        assert [bytes(d) for _, _, d in bag.messages()] == [w.data for w in written[:readable]]
        assert bag.files[0].error and any('tli_bag recover' in n for n in bag.notes)


def test_metadata_yaml_that_disagrees_is_said_and_the_files_are_believed(tmp_path):
    written = messages(30)
    write_disagreeing(tmp_path / 'bag', written)
    with BagReader(tmp_path / 'bag') as bag:
        assert bag.start_ns == written[0].stamp
        assert any('metadata.yaml says' in n for n in bag.notes), bag.notes
        # the QoS the channels recorded, not metadata.yaml's best effort
        assert all(q.reliability.name == 'RELIABLE' for c in bag.connections
                   for q in c.offered_qos)


def test_a_split_file_listed_but_missing_is_refused_by_name(tmp_path):
    write_split(tmp_path / 'bag', messages(30), files=3)
    (tmp_path / 'bag' / 'bag_1.mcap').unlink()
    with pytest.raises(BagError, match='bag_1.mcap.*not there.*tli_bag recover'):
        BagReader(tmp_path / 'bag')


@pytest.mark.parametrize('content, match', [
    (b'#ROSBAG V2.0\n' + bytes(100), 'ROS 1 bag'),
    (b'not a bag at all' * 8, 'neither an MCAP nor a sqlite3'),
    (b'\x89MCAP0\r\n' + b'\x01' * 20, 'not a readable MCAP'),
])
def test_foreign_and_broken_files_get_a_clear_refusal(tmp_path, content, match):
    path = tmp_path / 'x.mcap'
    path.write_bytes(content)
    with pytest.raises(BagError, match=match):
        BagReader(path)
    with pytest.raises(BagError, match='no such file'):
        BagReader(tmp_path / 'nothing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='not a bag'):
        BagReader(tmp_path / 'empty')


def test_info_shows_what_ros2_bag_info_shows_from_the_files(tmp_path):
    written = messages(60, uninstalled=True)
    write_disagreeing(tmp_path / 'bag', written)
    write_rosbags(tmp_path / 'sq', written, 'sqlite3')
    write_rosbags(tmp_path / 'one', written, 'sqlite3')
    tool = str(executable('tli_bringup', 'tli_bag'))
    counts = {t: len(ws) for t, ws in _by_topic(written).items()}
    for path, storage in ((tmp_path / 'bag', 'mcap'), (tmp_path / 'sq', 'sqlite3'),
                          (single_file(tmp_path / 'one'), 'sqlite3')):
        out = subprocess.run([tool, 'info', str(path)], capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 0, out.stderr
        lines = out.stdout.splitlines()
        field = {line[:19].strip(): line[19:] for line in lines if line[:1] != ' '}
        assert field['Storage id:'] == storage
        assert field['Messages:'] == str(len(written))
        seconds = (written[-1].stamp - T0) / 1e9
        assert field['Duration:'] == f'{seconds:.9f}s'
        assert field['Start:'].endswith(f'({T0 // 10**9}.{T0 % 10**9:09d})')
        for topic, n in counts.items():
            assert any(f'Topic: {topic} |' in line and f'| Count: {n} |' in line
                       for line in lines), (topic, out.stdout)
    bad = subprocess.run([tool, 'info', str(tmp_path / 'nothing')], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and 'no such file' in bad.stderr and not bad.stdout
