"""The controllers: the paper's F-AIHSMC law (``faihsmc``, surfaces in ``faihsmc_surfaces``) and
the baselines (``hsmc``, ``ahsmc``, ``pid``), built by name through ``registry`` (the one list of
controllers); their settings table, checks, parameters and gains files beside them. Pure: no I/O."""
