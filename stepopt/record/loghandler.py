"""A :class:`logging.Handler` that forwards Python logging to a session's ``/stepopt/log`` topic."""

from __future__ import annotations

import logging

from stepopt.record.convert.log import log_message
from stepopt.record.errors import RecordingError
from stepopt.record.topics import LOG, Topic
from stepopt.record.writer import Recorder


class RecorderLogHandler(logging.Handler):
    """Forwards each record to ``recorder`` as a ``foxglove.Log`` on ``topic``.

    Never raises into the caller (a full queue drops the record and counts it; a closed
    recorder is ignored). Records of the ``stepopt.record`` loggers are not forwarded,
    so that the recorder reporting on itself cannot feed itself.

    Example::

        handler = RecorderLogHandler(recorder)
        logging.getLogger().addHandler(handler)
        ...
        logging.getLogger().removeHandler(handler)
        recorder.close()
    """

    def __init__(self, recorder: Recorder, topic: Topic = LOG, level: int = logging.INFO) -> None:
        super().__init__(level)
        self.recorder = recorder
        self.topic = topic

    def emit(self, record: logging.LogRecord) -> None:
        if record.name == "stepopt.record" or record.name.startswith("stepopt.record."):
            return
        try:
            self.recorder.log(self.topic, log_message(self.recorder.now(), record))
        except RecordingError:
            pass  # closed: the session is over
        except Exception:
            self.handleError(record)
