# v_t: the verdict on a candidate update, with the figures it rests on.

std_msgs/Header header
string candidate_id
string plan_id
bool accepted
bool inconclusive             # rejected for want of evidence (too few samples, members or
                              # executions; a gain not yet significant): more may decide
float64[] baseline_scores     # per repeat: accuracy of the current objects on the check data
float64[] candidate_scores    # per repeat: accuracy of the candidate on the same check data
float64 mean_improvement      # mean of candidate - baseline over repeats
float64 lower_bound           # one-sided lower confidence bound of the improvement
float64 win_fraction          # fraction of repeats where candidate > baseline
float64 holdout_baseline      # accuracy on the fresh held-out episodes (NaN when not used)
float64 holdout_candidate     # same, for the candidate (NaN when not used)
string reason                 # why it was accepted or rejected
string[] evidence_ids         # evidence used for the verification
string[] criteria             # named checks of the verification (e.g. for a new category) ...
float64[] criterion_values    # ... the measured value of each ...
float64[] criterion_thresholds  # ... the level it was compared with ...
bool[] criterion_passed       # ... and whether it passed
