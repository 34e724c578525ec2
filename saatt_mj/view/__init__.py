"""Viewing recorded episodes: the rerun viewer launcher (:mod:`.launcher`, ``python -m
saatt_mj.view``), offscreen MuJoCo videos (:mod:`.video`) and the asset previews
(:mod:`.asset_previews`)."""
