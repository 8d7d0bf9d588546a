"""What the loop hands to a publisher thread between ticks: a bounded queue the loop pushes to (never blocking: a
full queue drops its oldest item, counted) and a daemon thread of its own, off the tick's CPU, that publishes each
item (`_publish`, the subclass's). A publish that raises costs that item (counted), never the thread. The zenoh
telemetry (flightcore/io/telemetry.py) and the ROS 2 publisher (flightcore/io/ros2.py) are both one."""

from __future__ import annotations

import os
import threading
from collections import deque

JOIN_S = 0.5  # how long a stop waits for the thread (it wakes at least every 0.5 s)


class QueuedPublisher:
    def _start_outbox(self, name: str, queue_max: int) -> None:
        self.queue: deque = deque(maxlen=queue_max)
        self.dropped = 0  # items the full queue dropped
        self.errors = 0  # items whose publishing failed
        self._wake = threading.Event()
        self._running = True
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _push(self, item) -> None:
        q = self.queue
        if len(q) == q.maxlen:
            self.dropped += 1  # deque(maxlen) drops the oldest itself
        q.append(item)
        self._wake.set()

    def _stop_outbox(self) -> None:
        """Stop the thread; what is still queued is dropped (a stop does not wait for it). A daemon thread stuck
        in a put is left behind after JOIN_S, not waited for."""
        self._running = False
        self._wake.set()
        self._thread.join(timeout=JOIN_S)

    def _publish(self, item) -> None:
        raise NotImplementedError

    def _run(self) -> None:
        try:  # off the tick's CPU where the loop is pinned: this thread may run on any
            os.sched_setaffinity(0, range(os.cpu_count() or 1))
        except OSError:
            pass
        while self._running:
            self._wake.wait(0.5)
            self._wake.clear()
            while self.queue:
                try:
                    item = self.queue.popleft()
                except IndexError:
                    break
                try:
                    self._publish(item)
                except Exception:  # a bad value must cost one item, never the thread
                    self.errors += 1
