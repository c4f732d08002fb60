# A configuration seen before comes back later in the run.
name: revisit
