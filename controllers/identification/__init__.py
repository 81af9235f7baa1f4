"""Model discovery: batch SINDy with model selection, recursive SINDy, and the update supervisor."""
