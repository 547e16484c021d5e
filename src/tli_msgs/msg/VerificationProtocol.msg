# How a candidate update is verified before it may change O_t.

uint32 repeats                # repeated train/check splits of the training evidence
float64 holdout_fraction      # fraction of each split used as check data (0..1)
float64 min_improvement       # mean gain over the current objects required to accept [0..1]
float64 min_win_fraction      # fraction of repeats in which the candidate must beat them [0..1]
float64 confidence            # one-sided confidence level of the lower bound on the gain (0..1)
bool use_fresh_holdout        # also check on fresh held-out episodes never used in training
float64 holdout_confidence    # one-sided confidence that the fresh held-out gain is no chance
                              # (exact sign test on the episodes the two models disagree on,
                              # its level shared among the 1 + holdout_extensions looks)
uint32 holdout_extensions     # more fresh batches verification may collect while the held-out
                              # gain is large enough but may still be chance
