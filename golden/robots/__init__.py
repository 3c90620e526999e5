"""Robot descriptions: serial arms in standard Denavit-Hartenberg form, read from TOML.

``load_robot(name_or_path)`` returns a validated :class:`Robot`; ``builtin_robots()`` lists the
names of the descriptions shipped with the package (``puma560``, ``stanford``, the planar arms
``planar2`` and ``planar3``).  Every problem
in a description raises :class:`RobotError` whose text is one line naming the file and, where
it applies, the link (``puma.toml: link 3: inertia is not symmetric positive semi-definite``).
The format is documented in ``docs/robots.md``.
"""

from .model import (
                    TASK_AXES,
                    Link,
                    Robot,
                    RobotError,
                    builtin_robots,
                    check_format,
                    exact_cos_sin,
                    load_robot,
                    parse_robot,
)

__all__ = ["TASK_AXES", "Link", "Robot", "RobotError", "builtin_robots", "check_format", "exact_cos_sin",
           "load_robot", "parse_robot"]
