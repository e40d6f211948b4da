"""Cell layout: smooth maps differentiated with respect to the table point, optimised, against a grid search."""
