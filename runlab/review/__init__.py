"""Review in Rerun: every artefact runlab makes, as ``.rrd`` recordings written headless.

Entry points:

- ``review_stage.run`` / stage ``review``: the store view, clip views and the CMG sweep of a store
  version under ``<data>/runs/review/v<version>/``, each checked with ``rerun rrd verify``.
- ``clip.record_clip``, ``store_view.record_store``, ``cmg_view.record_cmg``,
  ``rollout_view.record_rollout``: one view each, from arrays or the store.
- ``robot_model.robot_geometry`` + ``robot_log``: the G1 from its compiled MuJoCo model, shapes
  logged once, bodies moved per frame in columns.
- ``verify.verify_rrd`` / ``verify.rrd_contents``: check a recording and read it back.
- ``viewer.serve_web`` / ``viewer.spawn_native``: open recordings in the web or native viewer.
"""
