"""Analysis: statistics (IQM, stratified bootstrap, probability of improvement), figures of
runs and of the comparison study, episode animations."""
