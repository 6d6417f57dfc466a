(redundpost sample: orientation-only moves, timed by the orientation speed limit)
N10 G90 G21 G94
N20 G0 X500 Y0 Z50 A90 B0 C180
N30 G1 A100 F1000
N40 G1 B10
N50 G1 C170 B0 A90
N60 M30
