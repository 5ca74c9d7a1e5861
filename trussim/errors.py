"""One exception family for everything trussim refuses to do."""


class TrussimError(Exception):
    """Base class: every error trussim raises on purpose derives from this."""


class StructureError(TrussimError):
    """A structure file or built-in name is invalid; the message names the offending item."""


class ConfigError(TrussimError):
    """A scenario, CLI flag or parameter is invalid; the message lists the valid choices."""


class SceneError(TrussimError):
    """An MJCF scene or robot model cannot be built as asked."""


class InternalError(TrussimError):
    """A broken invariant inside trussim (a bug, never bad input): reported, not excused."""
