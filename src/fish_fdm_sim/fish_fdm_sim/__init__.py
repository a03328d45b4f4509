"""Stand-in for tracker plus robot: the learned FDM or the reference plant, driving /clock."""
