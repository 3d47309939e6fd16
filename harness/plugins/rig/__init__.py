"""The rig of chapter 5 as one built-in plugin: the simulated rig's compiled physics and packed
layout (`physics`), its trial cycle of section 5.3.1 with the cycle's own parameters (`cycle`),
the `rig` plant (`rig`) and the `rig-link` plant that drives a rig over the link (`link`), the
link's versioned line protocol (`protocol`, specified in docs/rig-protocol.md), its TCP and
serial transports (`transport`), the rig server (`server`) and the `poleharness rig serve`
command (`command`, entry-point group ``poleharness.commands``). `--disable-plugin rig` removes
the `rig` plant and the command. The rig's box decoders stay with the other decoders."""
