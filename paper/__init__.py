"""The paper's definitions (Ma, Sun and Song, F-AIHSMC), shared by the ground station and the
simulator: the experiments and controllers, the indicators, the published tables, Table 5, the
course features D1-D3; plus the text tables and plots both print them with. No project imports."""
