"""Sessions: MCAP recording that opens in Foxglove/Lichtblick, reading, checking, replay, reports.

Modules (import them directly; importing this package loads nothing):

- ``topics``: the topic contract (name, schema, what it carries, who publishes it);
- ``schemas``: the JSON Schemas (Foxglove's vendored, stepopt's own), bundling, validation;
  ``viewer``: what Foxglove/Lichtblick accept in a JSON Schema;
- ``foxglove``: Foxglove message building blocks; ``convert.*``: stepopt types -> messages;
- ``session``: metadata written first (version, commit, robot, config hash, config);
- ``writer``: :class:`~stepopt.record.writer.Recorder` (one writer thread, bounded queue);
  ``loghandler``: Python logging -> ``/stepopt/log``;
- ``simulation``: a walk's topics from the simulation's ``on_cycle``; ``perception``: head cameras and
  perception's estimates, recorded;
- ``reader``: decoded messages by topic, also from a killed process;
- ``check``: the session check; ``replay``: diff re-planned replies against recorded ones (the replanner,
  which knows the wire protocol, is ``services.replay``'s);
- ``series``: a session as arrays; ``report``: the paper's figures; ``render``: PyBullet posture images.

See ``docs/recording.md``.
"""
