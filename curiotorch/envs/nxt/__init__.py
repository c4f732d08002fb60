"""The LEGO NXT device layer (paper §2.1): LCP codec (:mod:`.lcp`), resource manager (:mod:`.link`), device
manager (:mod:`.devices`), the TorchRL env (:mod:`.env`, ``make_env("nxt", port=...)``), an emulated brick
(:mod:`.emulator`, ``python -m curiotorch.envs.nxt.emulator``) and the MuJoCo-driven twin (:mod:`.twin`,
``make_env("nxt_twin")``). See docs/nxt.md."""
