"""
ROS 2 MCAP bags written as rosbag2's MCAP storage writes them, from a queue on a thread.

File format (what ``ros2 bag``, Foxglove, ``rosbags`` and ``mcap_ros2`` expect): profile
``ros2``; one schema per type, encoding ``ros2msg``, data = the full definition
(:mod:`.msgdefs`); one channel per topic, message encoding ``cdr``, metadata
``offered_qos_profiles`` (:mod:`.qos`) and ``topic_type_hash``; message log time = the
receive time and publish time = the publisher's send time, both given by the caller with
each message (``rosbag2`` Jazzy: ``recv_timestamp`` / ``send_timestamp``, from the rmw
message info), never read from the message's header stamp; zstd chunks with message
indexes; statistics, summary and summary offsets; a ``rosbag2`` metadata record with the
segment's ``serialized_metadata``.

Crash safety: each segment is written as ``<final name>.part`` and renamed to its final name
once its summary is on disk. Segments rotate by size and by duration, so a SIGKILL or a power
loss costs at most the open segment (and even that one keeps its flushed chunks, which
:mod:`.reader` reads). A write error (disk full) aborts the open segment, keeps the earlier
ones intact, counts every lost message as dropped and sets :attr:`BagWriter.error`.

Output path rules (:func:`resolve_output`):

- ``x.mcap``: a single-file bag; later segments are ``x_1.mcap``, ``x_2.mcap``, ...
- an existing directory or a path ending in ``/`` (the default ``bags/``): a new rosbag2 bag
  directory ``rosbag2_YYYY_MM_DD-HH_MM_SS`` inside it;
- anything else: that bag directory. Bag directories hold ``<dir name>_<i>.mcap`` and a
  ``metadata.yaml`` rewritten after every finished segment.
"""
import collections
from dataclasses import dataclass, field
import datetime
import errno
import os
from pathlib import Path
import threading
import time
from typing import Callable, Dict, List, Optional, Tuple

from mcap.writer import CompressionType, IndexType, Writer
import yaml

from ..hw.threads import name_os_thread

LIBRARY = 'trampoline_quadruped mcap_recorder'
PART_SUFFIX = '.part'
#: the writer thread takes what is queued in batches this far apart: woken per message
#: (2600 a second in the twin) it took the GIL from the control loop's thread each time
BATCH_PERIOD_S = 0.02
COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}


@dataclass(frozen=True)
class TopicInfo:
    """What a channel needs: name, type (``pkg/msg/Type``), definition, QoS YAML, type hash."""

    topic: str
    msg_type: str
    definition: str
    offered_qos_profiles: str = ''
    type_hash: str = ''


@dataclass
class SegmentStats:
    """Counts and times of one segment (ns: log time, i.e. receive time)."""

    path: Path
    message_count: int = 0
    start_ns: Optional[int] = None
    end_ns: Optional[int] = None
    topic_counts: Dict[str, int] = field(default_factory=dict)

    @property
    def duration_ns(self) -> int:
        """Last minus first log time, 0 for an empty segment."""
        if self.start_ns is None or self.end_ns is None:
            return 0
        return self.end_ns - self.start_ns


def resolve_output(output: str, now: Optional[datetime.datetime] = None) -> Tuple[Path, bool]:
    """
    Where a recording goes: ``(path, is_dir)``.

    ``path`` is the first segment's file (``is_dir`` False) or the bag directory.
    """
    if not output:
        raise ValueError('output path is empty')
    if output.endswith('.mcap'):
        return Path(output), False
    path = Path(output)
    if output.endswith(('/', os.sep)) or path.is_dir():
        stamp = (now or datetime.datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        path = path / stamp
    return path, True


def segment_name(base: Path, is_dir: bool, index: int) -> Path:
    """File of segment ``index`` (0-based) of a bag at ``base`` (see module doc)."""
    if is_dir:
        return base / f'{base.name}_{index}.mcap'
    if index == 0:
        return base
    return base.with_name(f'{base.stem}_{index}.mcap')


class _Segment:
    """One MCAP file being written under its ``.part`` name."""

    def __init__(self, path: Path, compression: CompressionType, opener: Callable):
        self.stats = SegmentStats(path)
        self.part = path.with_name(path.name + PART_SUFFIX)
        self.durable = 0  # messages known to be on disk (after the last successful flush)
        self.pending_bytes = 0
        self.opened_mono = time.monotonic()
        self.last_flush_mono = self.opened_mono
        self._stream = opener(self.part)
        try:
            self._writer = Writer(self._stream, chunk_size=1 << 40, compression=compression,
                                  index_types=IndexType.ALL)
            self._writer.start(profile='ros2', library=LIBRARY)
            self._stream.flush()
            # The chunked writer writes the stream only at start, flush and finish: the
            # size on disk is taken there, not per message (a tell() is an lseek, and each
            # one hands the GIL back and forth with the control loop's thread).
            self._disk_bytes = self._stream.tell()
        except OSError:
            # Created but not started (e.g. disk full at the header): leave no empty
            # .part behind, or every retry would find it and fail with "file exists".
            for undo in (self._stream.close, self.part.unlink):
                try:
                    undo()          # close may fail again flushing onto the full disk
                except OSError:
                    pass
            raise
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self._sequence: Dict[str, int] = {}

    def size(self) -> int:
        """Bytes on disk plus the uncompressed size of the open chunk."""
        return self._disk_bytes + self.pending_bytes

    def write(self, info: TopicInfo, log_ns: int, data: bytes, pub_ns: int) -> None:
        cid = self._channels.get(info.topic)
        if cid is None:
            sid = self._schemas.get(info.msg_type)
            if sid is None:
                sid = self._writer.register_schema(info.msg_type, 'ros2msg',
                                                   info.definition.encode('utf-8'))
                self._schemas[info.msg_type] = sid
            meta = {'offered_qos_profiles': info.offered_qos_profiles}
            meta['topic_type_hash'] = info.type_hash
            cid = self._writer.register_channel(info.topic, 'cdr', sid, meta)
            self._channels[info.topic] = cid
        seq = self._sequence.get(info.topic, 0) + 1
        self._sequence[info.topic] = seq
        self._writer.add_message(cid, log_ns, data, pub_ns, sequence=seq & 0xFFFFFFFF)
        s = self.stats
        s.message_count += 1
        s.topic_counts[info.topic] = s.topic_counts.get(info.topic, 0) + 1
        s.start_ns = log_ns if s.start_ns is None else min(s.start_ns, log_ns)
        s.end_ns = log_ns if s.end_ns is None else max(s.end_ns, log_ns)
        self.pending_bytes += len(data) + 31

    def flush(self) -> None:
        """Close the open chunk and push it to the OS (raises OSError on a full disk)."""
        self._writer.flush()
        self._disk_bytes = self._stream.tell()
        self.pending_bytes = 0
        self.durable = self.stats.message_count
        self.last_flush_mono = time.monotonic()

    def finish(self, metadata: Dict[str, str], extra: Dict[str, str]) -> Path:
        """Write summary and metadata, fsync, rename to the final name."""
        self._writer.add_metadata('rosbag2', metadata)
        if extra:
            self._writer.add_metadata('trampoline_quadruped', extra)
        self._writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        os.replace(self.part, self.stats.path)
        _fsync_dir(self.stats.path.parent)
        return self.stats.path

    def abort(self) -> None:
        """Drop the file handle after a write error; the ``.part`` file stays as it is."""
        try:
            self._stream.close()
        except (OSError, ValueError):
            pass


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _open_binary(path: Path):
    return open(path, 'xb')


class BagWriter:
    """
    Thread + bounded queue in front of rotating MCAP segments.

    :meth:`push` never blocks: it queues ``(topic, receive time, CDR bytes)`` or counts the
    message as dropped (queue full, writer failed, closed). The writer thread writes,
    flushes every ``flush_period_s``, and rotates when a segment reaches ``max_bytes`` or has
    been open ``max_duration_s`` (0 = no limit). Counters are readable from any thread.

    :param output: see :func:`resolve_output`.
    :param compression: ``'zstd'`` (rosbag2's choice), ``'lz4'`` or ``'none'``.
    :param chunk_bytes: a chunk is closed at this uncompressed size [bytes].
    :param retry_s: after a write error, wait this long before trying a new segment [s].
    :param opener: ``opener(path) -> binary file`` (tests inject a disk that fills up).
    """

    def __init__(self, output: str, *, max_bytes: int = 0, max_duration_s: float = 0.0,
                 queue_size: int = 100000, compression: str = 'zstd',
                 chunk_bytes: int = 1 << 20, flush_period_s: float = 1.0,
                 retry_s: float = 5.0, opener: Optional[Callable] = None,
                 ros_distro: str = 'jazzy'):
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression must be one of {", ".join(COMPRESSIONS)}, '
                             f'got {compression!r}')
        if max_bytes < 0 or max_duration_s < 0 or queue_size < 1 or chunk_bytes < 1:
            raise ValueError('max_bytes, max_duration_s must be >= 0; queue_size, '
                             'chunk_bytes >= 1')
        self.base, self.is_dir = resolve_output(output)
        if self.is_dir:
            self.base.mkdir(parents=True, exist_ok=True)
        else:
            self.base.parent.mkdir(parents=True, exist_ok=True)
        self._compression = COMPRESSIONS[compression]
        self._compression_name = '' if compression == 'none' else compression
        self._max_bytes = int(max_bytes)
        self._max_duration_s = float(max_duration_s)
        self._chunk_bytes = int(chunk_bytes)
        self._flush_period_s = float(flush_period_s)
        self._retry_s = float(retry_s)
        self._opener = opener or _open_binary
        self._distro = ros_distro
        self._topics: Dict[str, TopicInfo] = {}
        # A deque, not a queue.Queue: append and popleft need no lock of their own (the GIL
        # makes them atomic), and Queue.put's lock, taken while the writer thread drains,
        # cost 15 us a message in the control loop's thread (measured, 13 messages a tick
        # in the lockstep twin). The writer is woken only when the deque turns non-empty.
        self._queue: collections.deque = collections.deque()
        self._queue_size = int(queue_size)
        self._wake = threading.Event()
        self._segment: Optional[_Segment] = None
        self._index = 0
        self._failed_mono: Optional[float] = None
        self._closed = False
        self._lock = threading.Lock()
        #: messages handed to :meth:`push`
        self.received = 0
        #: messages in finished segments or in the open one (lost ones subtracted)
        self.written = 0
        self.dropped_queue = 0
        self.dropped_error = 0
        #: times the writer thread woke and took what was queued (see BATCH_PERIOD_S)
        self.batches = 0
        #: finished (renamed) segment files, in order
        self.segments: List[Path] = []
        self.finished_stats: List[SegmentStats] = []
        #: last write error (None while all is well)
        self.error: Optional[str] = None
        self.topic_counts: Dict[str, int] = {}
        self._thread = threading.Thread(target=self._run, name='mcap_writer', daemon=True)
        self._thread.start()

    # -- producer side ---------------------------------------------------------------
    @property
    def dropped(self) -> int:
        """Messages lost: queue full, write errors, or pushed after close."""
        return self.dropped_queue + self.dropped_error

    @property
    def queue_depth(self) -> int:
        return len(self._queue)

    @property
    def current_path(self) -> Optional[Path]:
        """The ``.part`` file being written, if any."""
        seg = self._segment
        return seg.part if seg is not None else None

    def add_topic(self, info: TopicInfo) -> None:
        """Declare (or update, e.g. with the offered QoS) a topic before pushing to it."""
        self._topics[info.topic] = info

    def known_topics(self) -> Dict[str, TopicInfo]:
        return dict(self._topics)

    def push(self, topic: str, recv_ns: int, data: bytes, send_ns: Optional[int] = None
             ) -> bool:
        """
        Queue one message; False (and counted as dropped) if it cannot be queued.

        :param recv_ns: receive time [ns] -> the MCAP log time.
        :param send_ns: the publisher's send time [ns] -> the MCAP publish time; None or
            <= 0 (the middleware did not give one) -> the receive time.
        """
        self.received += 1
        if self._closed:
            self.dropped_queue += 1
            return False
        recv_ns = int(recv_ns)
        send_ns = recv_ns if send_ns is None or send_ns <= 0 else int(send_ns)
        q = self._queue
        if len(q) >= self._queue_size:
            self.dropped_queue += 1
            return False
        q.append((topic, recv_ns, bytes(data), send_ns))
        if len(q) == 1:
            self._wake.set()          # the writer may be waiting on an empty deque
        return True

    def close(self, timeout: Optional[float] = 30.0) -> List[Path]:
        """Drain the queue, finish the open segment, write metadata; returns the segments."""
        with self._lock:
            if self._closed:
                return list(self.segments)
            self._closed = True
        self._queue.append(None)
        self._wake.set()
        self._thread.join(timeout)
        return list(self.segments)

    # -- writer thread ----------------------------------------------------------------
    def _run(self) -> None:
        name_os_thread()
        try:
            self._loop()
        except Exception as exc:  # noqa: BLE001 - report, never die silently
            self.error = f'writer thread failed: {exc!r}'
            seg, self._segment = self._segment, None
            if seg is not None:
                seg.abort()
            self._closed = True
            q = self._queue
            while q:  # count what is still queued as dropped
                if q.popleft():
                    self.dropped_error += 1

    def _loop(self) -> None:
        q = self._queue
        while True:
            self._wake.wait(min(self._flush_period_s, 0.5))
            self._wake.clear()
            self.batches += 1
            done = False
            while q:                         # everything queued by now, then a pause
                item = q.popleft()
                if item is None:
                    done = True
                    break
                self._write(*item)
            self._housekeeping()
            if done:
                break
            time.sleep(BATCH_PERIOD_S)
        self._finish_segment()

    def _write(self, topic: str, recv_ns: int, data: bytes, send_ns: int) -> None:
        info = self._topics.get(topic)
        if info is None:
            self.dropped_error += 1
            self.error = f'message on undeclared topic {topic!r}'
            return
        seg = self._segment
        if seg is not None and self._rotation_due(seg):
            self._finish_segment()
            seg = None
        if seg is None:
            seg = self._open_segment()
            if seg is None:
                self.dropped_error += 1
                return
        try:
            seg.write(info, recv_ns, data, send_ns)
            self.written += 1
            self.topic_counts[topic] = self.topic_counts.get(topic, 0) + 1
            if seg.pending_bytes >= self._chunk_bytes:
                seg.flush()
        except OSError as exc:
            self._fail(seg, exc)

    def _housekeeping(self) -> None:
        seg = self._segment
        if seg is None:
            return
        try:
            if self._rotation_due(seg):
                self._finish_segment()
            elif (seg.pending_bytes
                  and time.monotonic() - seg.last_flush_mono >= self._flush_period_s):
                seg.flush()
        except OSError as exc:
            self._fail(seg, exc)

    def _rotation_due(self, seg: _Segment) -> bool:
        if seg.stats.message_count == 0:
            return False
        if self._max_bytes and seg.size() >= self._max_bytes:
            return True
        return bool(self._max_duration_s
                    and time.monotonic() - seg.opened_mono >= self._max_duration_s)

    def _open_segment(self) -> Optional[_Segment]:
        if self._failed_mono is not None \
                and time.monotonic() - self._failed_mono < self._retry_s:
            return None
        path = segment_name(self.base, self.is_dir, self._index)
        try:
            if path.exists():
                raise OSError(errno.EEXIST, 'segment file exists already', str(path))
            seg = _Segment(path, self._compression, self._opener)
        except OSError as exc:
            self._failed_mono = time.monotonic()
            reason = 'disk full' if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
            self.error = f'cannot open {path}: {reason}'
            return None
        self._index += 1
        self._segment = seg
        return seg

    def _fail(self, seg: _Segment, exc: OSError) -> None:
        """Handle a write error: the open segment is lost from its last durable flush on."""
        lost = seg.stats.message_count - seg.durable
        self.dropped_error += lost
        self.written -= lost
        reason = 'disk full' if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
        self.error = (f'write to {seg.part} failed ({reason}); {lost} messages lost, '
                      f'{len(self.segments)} earlier segments intact')
        seg.abort()
        self._segment = None
        self._failed_mono = time.monotonic()

    def _finish_segment(self) -> None:
        seg = self._segment
        if seg is None:
            return
        self._segment = None
        try:
            seg.flush()
            meta = {'serialized_metadata': self._serialized_metadata([seg.stats])}
            extra = {'dropped': str(self.dropped), 'dropped_queue_full': str(self.dropped_queue),
                     'dropped_write_error': str(self.dropped_error),
                     'received': str(self.received)}
            path = seg.finish(meta, extra)
        except OSError as exc:
            self._fail(seg, exc)
            return
        self.segments.append(path)
        self.finished_stats.append(seg.stats)
        if self.is_dir:
            try:
                self._write_metadata_yaml()
            except OSError as exc:
                self.error = f'cannot write {self.base / "metadata.yaml"}: {exc}'

    # -- rosbag2 metadata ---------------------------------------------------------------
    def _bag_dict(self, stats: List[SegmentStats]) -> dict:
        counts: Dict[str, int] = {}
        for s in stats:
            for topic, n in s.topic_counts.items():
                counts[topic] = counts.get(topic, 0) + n
        starts = [s.start_ns for s in stats if s.start_ns is not None]
        ends = [s.end_ns for s in stats if s.end_ns is not None]
        start = min(starts) if starts else 0
        duration = (max(ends) - start) if ends else 0
        topics = []
        for topic, n in counts.items():
            info = self._topics[topic]
            qos = yaml.safe_load(info.offered_qos_profiles) if info.offered_qos_profiles else []
            topics.append({'topic_metadata': {
                'name': topic, 'type': info.msg_type, 'serialization_format': 'cdr',
                'offered_qos_profiles': qos or [], 'type_description_hash': info.type_hash},
                'message_count': n})
        return {
            'version': 9,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(counts.values()),
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [s.path.name for s in stats],
            'files': [{'path': s.path.name,
                       'starting_time': {'nanoseconds_since_epoch': s.start_ns or 0},
                       'duration': {'nanoseconds': s.duration_ns},
                       'message_count': s.message_count} for s in stats],
            'custom_data': {'dropped': str(self.dropped), 'received': str(self.received)},
            'ros_distro': self._distro,
        }

    def _serialized_metadata(self, stats: List[SegmentStats]) -> str:
        return yaml.safe_dump(self._bag_dict(stats), sort_keys=False).strip()

    def _write_metadata_yaml(self) -> None:
        text = yaml.safe_dump({'rosbag2_bagfile_information': self._bag_dict(
            self.finished_stats)}, sort_keys=False)
        tmp = self.base / 'metadata.yaml.tmp'
        tmp.write_text(text, encoding='utf-8')
        os.replace(tmp, self.base / 'metadata.yaml')
