"""What the artifact commands do, without the command line: package, describe, export, verify.

The ``lieskill`` commands of the artifact area (:mod:`lieskill.cli.artifact`) parse
their options, call these modules and print what they return:

* :mod:`~lieskill.artifacts.packaging`: package a trained skill folder with what its
  workspace records (config, inputs, frames, limits, signing key), and the
  workspace's tasks once all their skills are packaged;
* :mod:`~lieskill.artifacts.summary`: the rows of ``lieskill info``;
* :mod:`~lieskill.artifacts.export`: a skill's or task's rollout written as CSV, an
  MCAP file or a rosbag2 folder;
* :mod:`~lieskill.artifacts.verify`: re-run an artifact's recorded pipeline and compare.

Layering: this package sits between the pipeline and the CLI (it uses
``pipeline``, ``stages`` and ``runtime``; nothing below the CLI imports it), so
the runtime stays free of rosbags, pandas and the stages.
"""
