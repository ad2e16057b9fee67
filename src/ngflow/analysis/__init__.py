"""Analysis of profiles: the mu-I locus, cooperativity length inferred from data, and calibration."""
