"""Coupling of the FE apparatus with the MBD finger: schemes, acceleration, convergence, checks.

Objects in the spirit of preCICE's: a scheme solves one window's exchange
(:mod:`.schemes`), with an acceleration (:mod:`.acceleration`) and convergence
measures (:mod:`.convergence`) on the exchanged fields (:mod:`.fields`); the
apparatus partner follows a one-method protocol (:mod:`.apparatus`).
"""
