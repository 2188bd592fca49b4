use asom_data::synth::{dataset, SynthConfig};
use asom_model::PipelineConfig;
use std::time::Instant;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let cfg_text = std::fs::read_to_string(&args[1]).unwrap();
    let config = PipelineConfig::from_toml(&cfg_text).unwrap();
    let data = dataset(&SynthConfig { subjects: 10, ..Default::default() });
    let train: Vec<usize> = (0..data.sequences.len()).filter(|&i| data.sequences[i].subject <= 7).collect();
    let test: Vec<usize> = (0..data.sequences.len()).filter(|&i| data.sequences[i].subject > 7).collect();
    let (tr, te) = (data.subset(&train), data.subset(&test));
    let t = Instant::now();
    let p = config.fit(&tr, 1, &mut |_| {}).unwrap();
    println!("fit {:?} k_max {} joints {:?}", t.elapsed(), p.k_max(), p.preprocessor().selected_joints());
    for frac in [0.0, 0.1, 0.2, 0.3, 0.4, 0.5] {
        if p.asom().is_none() && frac > 0.0 { break; } let e = p.evaluate(&te.sequences, frac).unwrap();
        let etr = p.evaluate(&tr.sequences, frac).unwrap();
        println!("p={frac} test {:.3} train {:.3}", e.accuracy, etr.accuracy);
    }
    if let Some(a) = p.asom() {
        let s = p.preprocessor().encode(&te.sequences[0].sequence).unwrap();
        let full = a.run(&s, 0, false);
        let half = a.run(&s[..s.len()/2], s.len()-s.len()/2, false);
        let mut st = a.start(); let mut k = 0usize; let mut n = 0usize;
        for sq in &te.sequences { st.reset(); for x in p.preprocessor().encode(&sq.sequence).unwrap() { a.observe(&mut st, &x); k += st.feedback.len(); n += 1; } }
        println!("mean feedback {:.1}", k as f64 / n as f64);
        println!("full {:?}\nsim  {:?}", full.winners, half.winners);
    }
}
