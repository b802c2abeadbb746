"""Rerun recordings: one module per recording (only this package imports rerun).

A failed write of a recording's file sink is reported by orepass itself, in one line
(`rrd_whole.rrd_problem`); rerun would log it too, as two or three more lines on stderr. Its
logger reads RUST_LOG once, when rerun is loaded, so the default is set here, before any
module of this package imports rerun; a RUST_LOG of the user's wins.
"""

import os

os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd::file_sink=off,"
                                  "re_log_encoding::rrd::encoder=off,"
                                  "re_sdk::recording_stream=off")
