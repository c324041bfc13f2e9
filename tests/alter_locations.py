"""The two locations the emulator's ALTER test programs move between, as a ``.LOCATIONS``
section of a VAL-II program file: ``a``, the tool point at the emulator's READY joints,
and ``b``, 50 mm from it along WORLD X (X Y Z mm, O A T degrees, in WORLD)."""

LOCATIONS = """\
.LOCATIONS
a 596.30 -150.05 657.45 90 0 0
b 646.30 -150.05 657.45 90 0 0
.END
"""
