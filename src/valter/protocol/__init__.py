"""The VAL-II external ALTER wire protocol, sans-I/O (protocols/val2-alter.md).

Layers, each its own module: :mod:`~valter.protocol.crc` (DDCMP CRC-16),
:mod:`~valter.protocol.ddcmp` (frames and the framer), :mod:`~valter.protocol.link` (the
DDCMP link state machine), :mod:`~valter.protocol.messages` (application messages, with
their vocabulary in :mod:`~valter.protocol.wire_types`), :mod:`~valter.protocol.timing`
(the line model and the per-rate budget, spec section 8; :mod:`~valter.protocol.timing_tables`
renders the spec's tables), :mod:`~valter.protocol.alter_session` (the ALTER session
machine both roles share), :mod:`~valter.protocol.describe` (JSON descriptions). No module
here does I/O, starts a thread or touches asyncio: bytes in, events and bytes out. The
package re-exports what each layer lists in its ``__all__``.
"""

from valter.protocol import alter_session, crc, ddcmp, link, messages, timing, wire_types
from valter.protocol.alter_session import *
from valter.protocol.crc import *
from valter.protocol.ddcmp import *
from valter.protocol.link import *
from valter.protocol.messages import *
from valter.protocol.timing import *
from valter.protocol.wire_types import *

#: each layer's own ``__all__`` (the module says what it exports; nothing is listed twice)
__all__ = [
    *alter_session.__all__,
    *crc.__all__,
    *ddcmp.__all__,
    *link.__all__,
    *messages.__all__,
    *timing.__all__,
    *wire_types.__all__,
]
