"""The canonical signals of a force-control test: name, unit and meaning.

Every log reader maps a file's channels onto these names; rig files name sensors by
them.  Plain data, so that reading a rig file does not import the log readers.
"""

#: Canonical signals: name -> (unit, meaning).
SIGNALS: dict[str, tuple[str, str]] = {
    "x_cmd": ("m", "position command into the inner loop"),
    "x_p": ("m", "measured piston displacement"),
    "f": ("N", "load cell, force through the added compliance"),
    "x_st": ("m", "measured structure displacement"),
    "f_des": ("N", "desired force (force-control runs)"),
    "u": ("V", "valve command"),
    "dp": ("Pa", "differential pressure"),
}
