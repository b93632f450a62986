"""Methods as compositions of the shared loop: BC, GAIL, and the paper's BC + GAIL."""
