//! What the issue-17 examples share: the people held out in turn on each data set
//! (validation: held-out training people; test: the cross-subject test people) and the
//! config their models are made with.

use asom_data::msr::{self, Coordinates, Subset};
use asom_model::{Dataset, PipelineConfig};

const RECOMMENDED: &str = include_str!("../../../../configs/recommended.toml");
const FLORENCE: &str = include_str!("../../../../configs/reproduce-florence.toml");

/// The people held out in turn, and who may train.
pub struct Folds {
    pub people: Vec<Vec<u32>>,
    pub train: fn(u32) -> bool,
}

/// The data set, its folds, and the config: configs/recommended.toml (Florence: its
/// reproduction config with canonical bones and the softmax readout, run 18's). `people`:
/// `test` holds out the test people; `validation` run 22's validation people;
/// `validation-all` each training person in turn (MSR: the five odd subjects; Florence:
/// actors 1-7).
pub fn setting(which: &str, people: &str) -> (Dataset, Folds, PipelineConfig) {
    assert!(matches!(people, "test" | "validation" | "validation-all"), "people: test, validation or validation-all, not {people}");
    let (test, all) = (people == "test", people == "validation-all");
    let root = asom_data::data_dir(None).expect("ASOM_DATA_DIR");
    match which {
        "msr1" | "msr2" | "msr-as1" | "msr-as2" | "msr-as3" => {
            let subset = match which {
                "msr1" => Subset::Msr1,
                "msr2" => Subset::Msr2,
                "msr-as1" => Subset::As1,
                "msr-as2" => Subset::As2,
                _ => Subset::As3,
            };
            let (data, _) = msr::load(&root.join("msr-action3d"), subset, Coordinates::Real3d).expect("loads");
            let held_out = if all { vec![vec![1], vec![3], vec![5], vec![7], vec![9]] } else { vec![vec![7], vec![9]] };
            let folds = if test { Folds { people: vec![vec![2, 4, 6, 8, 10]], train: |_| true } } else { Folds { people: held_out, train: |s| s % 2 == 1 } };
            (data, folds, PipelineConfig::from_toml(RECOMMENDED).expect("valid"))
        }
        "florence" => {
            let (data, _) = asom_data::florence::load(&root.join("florence3d")).expect("loads");
            // The Florence models' preprocessing: its reproduction config with canonical bones.
            let text = format!("{}\n", FLORENCE).replace("[preprocess]\n", "[preprocess]\nbones = \"canonical\"\n") + "\n[output]\nclassifier = \"softmax\"\n";
            let config = PipelineConfig::from_toml(&text).expect("valid");
            let held_out = if all { (1..=7).map(|a| vec![a]).collect() } else { vec![vec![5], vec![6], vec![7]] };
            let folds = if test { Folds { people: (1..=10).map(|a| vec![a]).collect(), train: |_| true } } else { Folds { people: held_out, train: |s| s <= 7 } };
            (data, folds, config)
        }
        other => panic!("unknown data set {other}"),
    }
}

/// The people and models named on the command line of the examples that read held-out
/// people with given models: `DATASET PERSON MODEL...` holds a training person out
/// (validation-all); `DATASET test PEOPLE MODEL...` reads test people (MSR: `even`;
/// Florence: one actor) with models trained on everyone else.
// Each example compiles this module on its own, and not every one reads its arguments so.
#[allow(dead_code)]
pub struct HeldOut {
    pub which: String,
    pub held_out: Vec<u32>,
    pub data: Dataset,
    pub folds: Folds,
    /// Where the model files begin among the arguments.
    pub first_model: usize,
}

// Each example compiles this module on its own, and not every one reads its arguments so.
#[allow(dead_code)]
pub fn held_out(args: &[String]) -> HeldOut {
    let which = args.get(1).map_or("msr2", String::as_str).to_string();
    let (people, held, first_model) = if args.get(2).map(String::as_str) == Some("test") { ("test", args.get(3), 4) } else { ("validation-all", args.get(2), 3) };
    let held_out: Vec<u32> = match held.map(String::as_str) {
        Some("even") => vec![2, 4, 6, 8, 10],
        Some(person) => vec![person.parse().expect("a person's number")],
        None => panic!("the held-out person"),
    };
    let (data, folds, _) = setting(&which, people);
    assert!(folds.people.contains(&held_out), "{held_out:?} are not {people} people of {which}");
    HeldOut { which, held_out, data, folds, first_model }
}
