"""The joint drive as both sides of the wire see it: description, PDO layouts, CiA 402, units."""
