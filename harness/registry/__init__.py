"""The plugin registry: entry points loaded into entries, the registration checks, and a plugin's failures attributed
to it."""
