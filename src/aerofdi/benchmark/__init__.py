"""`aerofdi benchmark`: a blind test campaign scored as an operator meets the diagnoser (issue 14)."""
