# M_t: a trained recognition model held by the learning node.

string model_id
string model_type           # estimator name, e.g. 'random_forest'
string[] input_features     # feature names, in the order the model consumes them
string[] classes            # output categories the model can return
float64 validation_score    # cross-validated accuracy on its training data [0..1]
uint32 training_samples
float64 novelty_threshold   # open-set: novelty scores above it are unexplained
