# Every latched pair of the fleet, published by dock_coordinator on /fleet/couplings (transient local,
# depth 1) whenever a pair latches or is released. A robot named in a pair moves only as part of it.
builtin_interfaces/Time stamp
Coupling[] pairs
